// The one place where spec.proto's matrices and vectors become Eigen's, and back.
#ifndef ALICEBENCH_WORKER_MODEL_PROTO_EIGEN_H_
#define ALICEBENCH_WORKER_MODEL_PROTO_EIGEN_H_

#include "alicebench/v1/spec.pb.h"
#include "worker/linalg.h"

namespace alicebench {

// REQUIRES: m.data_size() == m.rows() * m.cols() (ValidateSpec checks it).
inline Mat FromProto(const v1::Matrix& m) {
  Mat out(m.rows(), m.cols());
  for (int i = 0; i < static_cast<int>(m.rows()); ++i)
    for (int j = 0; j < static_cast<int>(m.cols()); ++j) out(i, j) = m.data(i * m.cols() + j);
  return out;
}

inline Vec FromProto(const google::protobuf::RepeatedField<double>& v) {
  Vec out(v.size());
  for (int i = 0; i < v.size(); ++i) out(i) = v.Get(i);
  return out;
}

inline v1::Matrix ToProto(const Mat& m) {
  v1::Matrix out;
  out.set_rows(static_cast<uint32_t>(m.rows()));
  out.set_cols(static_cast<uint32_t>(m.cols()));
  for (int i = 0; i < m.rows(); ++i)
    for (int j = 0; j < m.cols(); ++j) out.add_data(m(i, j));
  return out;
}

}  // namespace alicebench

#endif  // ALICEBENCH_WORKER_MODEL_PROTO_EIGEN_H_
