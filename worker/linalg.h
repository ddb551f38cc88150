// The engine's dense linear algebra: Eigen's dynamic matrix and vector, nothing else. Pure
// Eigen (no protobuf): proto <-> Eigen conversions live in worker/model/proto_eigen.h.
#ifndef ALICEBENCH_WORKER_LINALG_H_
#define ALICEBENCH_WORKER_LINALG_H_

#include <Eigen/Dense>

namespace alicebench {

using Mat = Eigen::MatrixXd;
using Vec = Eigen::VectorXd;

}  // namespace alicebench

#endif  // ALICEBENCH_WORKER_LINALG_H_
