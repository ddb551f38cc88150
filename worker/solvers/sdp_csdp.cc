// The CSDP 6.2 back end of worker/solvers/sdp.h (Debian libsdp-dev).
//
// CSDP's primal is  maximise tr(C X)  s.t.  tr(A_i X) = a_i, X PSD;  its dual is
//   minimise a'y  s.t.  sum_i y_i A_i - C = Z PSD,
// which is our problem with y = x, A_i = F_i, a = c and C = -F_0 (our constant enters negated).
//
// easy_sdp() cannot be used: it reads its parameters from a file "param.csdp" in the current
// directory and prints to stdout. So this file does the set-up easy_sdp documents (sparse
// constraint blocks, the per-block cross links, the fill structure, work storage) and calls sdp()
// itself with print level 0 and parameters set here.
#include <csdp/declarations.h>

#include <cstdlib>
#include <cstring>
#include <mutex>

#include "absl/strings/str_cat.h"
#include "worker/solvers/sdp_internal.h"

namespace alicebench::sdp_internal {
namespace {

// op_o.c keeps its work matrices in `static double **work`: one solve at a time.
std::mutex& CsdpMutex() {
  static std::mutex* mu = new std::mutex;
  return *mu;
}

// CSDP's documented default parameters (its param.csdp), with our tolerance for the three
// stopping tests. pinftol/dinftol: the ratio at which a certificate of infeasibility is accepted.
paramstruc CsdpParameters(const SdpOptions& options) {
  paramstruc p;
  p.axtol = options.tolerance;
  p.atytol = options.tolerance;
  p.objtol = options.tolerance;
  p.pinftol = 1.0e8;
  p.dinftol = 1.0e8;
  p.maxiter = options.max_iterations;
  p.minstepfrac = 0.90;
  p.maxstepfrac = 0.97;
  p.minstepp = 1.0e-8;
  p.minstepd = 1.0e-8;
  p.usexzgap = 1;
  p.tweakgap = 0;
  p.affine = 0;
  p.perturbobj = 1;
  p.fastmode = 0;
  return p;
}

template <typename T>
T* Alloc(size_t count) {
  // calloc: CSDP frees with free(); count + 1 because CSDP indexes vectors from 1.
  return static_cast<T*>(std::calloc(count + 1, sizeof(T)));
}

// Everything sdp() needs, owned here and released in the destructor (CSDP's own free routines
// for what it allocated).
class CsdpWorkspace {
 public:
  CsdpWorkspace() = default;
  CsdpWorkspace(const CsdpWorkspace&) = delete;
  CsdpWorkspace& operator=(const CsdpWorkspace&) = delete;
  ~CsdpWorkspace() {
    if (have_work_) {
      free_mat(work1);
      free_mat(work2);
      free_mat(work3);
      free_mat_packed(bestx);
      free_mat_packed(bestz);
      free_mat_packed(cholxinv);
      free_mat_packed(cholzinv);
      free_mat(Zi);
      free_mat(dZ);
      free_mat(dX);
    }
    for (double* v : {besty, workvec1, workvec2, workvec3, workvec4, workvec5, workvec6, workvec7,
                      workvec8, diagO, rhs, dy, dy1, Fp, O}) {
      std::free(v);
    }
    std::free(byblocks);
    sparseblock* ptr = fill.blocks;
    while (ptr != nullptr) {
      sparseblock* next = ptr->next;
      std::free(ptr->entries);
      std::free(ptr->iindices);
      std::free(ptr->jindices);
      std::free(ptr);
      ptr = next;
    }
    if (have_problem_) free_prob(n, k, C, a, constraints, X, y, Z);
  }

  int n = 0, k = 0;
  blockmatrix C{}, X{}, Z{};
  double* a = nullptr;
  double* y = nullptr;
  constraintmatrix* constraints = nullptr;
  bool have_problem_ = false;

  constraintmatrix fill{nullptr};
  sparseblock** byblocks = nullptr;
  blockmatrix work1{}, work2{}, work3{}, bestx{}, bestz{}, cholxinv{}, cholzinv{}, Zi{}, dZ{}, dX{};
  bool have_work_ = false;
  double *besty = nullptr, *workvec1 = nullptr, *workvec2 = nullptr, *workvec3 = nullptr,
         *workvec4 = nullptr, *workvec5 = nullptr, *workvec6 = nullptr, *workvec7 = nullptr,
         *workvec8 = nullptr, *diagO = nullptr, *rhs = nullptr, *dy = nullptr, *dy1 = nullptr,
         *Fp = nullptr, *O = nullptr;
};

const char* ReturnCodeName(int code) {
  switch (code) {
    case 0:
      return "0 (solved)";
    case 1:
      return "1 (primal infeasible)";
    case 2:
      return "2 (dual infeasible)";
    case 3:
      return "3 (reduced accuracy)";
    case 4:
      return "4 (maximum iterations)";
    case 5:
      return "5 (stuck at edge of primal feasibility)";
    case 6:
      return "6 (stuck at edge of dual feasibility)";
    case 7:
      return "7 (lack of progress)";
    case 8:
      return "8 (X, Z or O singular)";
    case 9:
      return "9 (NaN or Inf)";
    default:
      return "unknown return code";
  }
}

}  // namespace

absl::StatusOr<RawResult> SolveWithCsdp(const LmiProblem& problem,
                                        const std::vector<LmiProblem::Entry>& entries,
                                        const SdpOptions& options) {
  std::lock_guard<std::mutex> lock(CsdpMutex());
  CsdpWorkspace w;
  const int L = problem.num_blocks();
  w.k = problem.num_variables();
  w.n = 0;
  for (int l = 0; l < L; ++l) w.n += problem.block_size(l);
  const int n = w.n, k = w.k;

  // C = -F_0, dense per block (column-major, 1-based through ijtok) or a diagonal vector.
  w.C.nblocks = L;
  w.C.blocks = Alloc<blockrec>(L);
  for (int l = 0; l < L; ++l) {
    blockrec& b = w.C.blocks[l + 1];
    b.blocksize = problem.block_size(l);
    if (problem.block_kind(l) == LmiProblem::BlockKind::kDiagonal) {
      b.blockcategory = DIAG;
      b.data.vec = Alloc<double>(b.blocksize);
    } else {
      b.blockcategory = MATRIX;
      b.data.mat = Alloc<double>(static_cast<size_t>(b.blocksize) * b.blocksize);
    }
  }
  w.a = Alloc<double>(k);
  for (int i = 0; i < k; ++i) w.a[i + 1] = problem.objective()(i);
  w.constraints = Alloc<constraintmatrix>(k);

  // `entries` is sorted by (var, block, i, j), constants (var -1) first.
  size_t e = 0;
  for (; e < entries.size() && entries[e].var == -1; ++e) {
    const LmiProblem::Entry& en = entries[e];
    blockrec& b = w.C.blocks[en.block + 1];
    if (b.blockcategory == DIAG) {
      b.data.vec[en.i + 1] = -en.value;
    } else {
      b.data.mat[ijtok(en.i + 1, en.j + 1, b.blocksize)] = -en.value;
      b.data.mat[ijtok(en.j + 1, en.i + 1, b.blocksize)] = -en.value;
    }
  }
  // One sparse block per (variable, block), linked in increasing block order.
  while (e < entries.size()) {
    const int var = entries[e].var;
    sparseblock** tail = &w.constraints[var + 1].blocks;
    while (e < entries.size() && entries[e].var == var) {
      const int block = entries[e].block;
      size_t end = e;
      while (end < entries.size() && entries[end].var == var && entries[end].block == block) {
        ++end;
      }
      const int count = static_cast<int>(end - e);
      sparseblock* sb = Alloc<sparseblock>(0);
      sb->next = nullptr;
      sb->nextbyblock = nullptr;
      sb->entries = Alloc<double>(count);
      sb->iindices = Alloc<int>(count);
      sb->jindices = Alloc<int>(count);
      sb->numentries = count;
      sb->blocknum = block + 1;
      sb->blocksize = problem.block_size(block);
      sb->constraintnum = var + 1;
      for (int p = 0; p < count; ++p) {
        // Upper triangle, sorted by (i, j): the order CSDP's sort_entries would produce.
        sb->iindices[p + 1] = entries[e + p].i + 1;
        sb->jindices[p + 1] = entries[e + p].j + 1;
        sb->entries[p + 1] = entries[e + p].value;
      }
      // Treat a block as dense in the Schur complement when its entries are many relative to
      // the block (the rule easy_sdp applies, tuned by CSDP's author); diagonal blocks never.
      const double dense_work = 1.0 * k * k * count * count;
      const double sparse_work = 0.125 * k * sb->blocksize * sb->blocksize * sb->blocksize;
      sb->issparse = (dense_work > sparse_work && count > 5) ? 0 : 1;
      if (w.C.blocks[block + 1].blockcategory == DIAG) sb->issparse = 1;
      *tail = sb;
      tail = &sb->next;
      e = end;
    }
  }

  initsoln(n, k, w.C, w.a, w.constraints, &w.X, &w.y, &w.Z);
  w.have_problem_ = true;

  // Cross links: for each block, the chain of the constraints that touch it, in order.
  std::vector<sparseblock*> last_in_block(L + 1, nullptr);
  w.byblocks = Alloc<sparseblock*>(L);
  for (int i = 1; i <= k; ++i) {
    for (sparseblock* p = w.constraints[i].blocks; p != nullptr; p = p->next) {
      if (last_in_block[p->blocknum] == nullptr) {
        w.byblocks[p->blocknum] = p;
      } else {
        last_in_block[p->blocknum]->nextbyblock = p;
      }
      last_in_block[p->blocknum] = p;
    }
  }

  alloc_mat(w.C, &w.work1);
  alloc_mat(w.C, &w.work2);
  alloc_mat(w.C, &w.work3);
  alloc_mat_packed(w.C, &w.bestx);
  alloc_mat_packed(w.C, &w.bestz);
  alloc_mat_packed(w.C, &w.cholxinv);
  alloc_mat_packed(w.C, &w.cholzinv);
  alloc_mat(w.C, &w.Zi);
  alloc_mat(w.C, &w.dZ);
  alloc_mat(w.C, &w.dX);
  w.have_work_ = true;
  const int nk = n > k ? n : k;
  w.besty = Alloc<double>(k);
  for (double** v : {&w.workvec1, &w.workvec2, &w.workvec3, &w.workvec4, &w.workvec5, &w.workvec6,
                     &w.workvec7, &w.workvec8, &w.diagO}) {
    *v = Alloc<double>(nk);
  }
  for (double** v : {&w.rhs, &w.dy, &w.dy1, &w.Fp}) *v = Alloc<double>(k);
  const int ldam = (k % 2 == 0) ? k + 1 : k;  // CSDP's leading dimension for O
  w.O = Alloc<double>(static_cast<size_t>(ldam) * ldam);
  if (w.O == nullptr || w.besty == nullptr || w.Fp == nullptr || w.byblocks == nullptr) {
    return absl::ResourceExhaustedError("csdp: out of memory for the work storage");
  }
  makefill(k, w.C, w.constraints, &w.fill, w.work1, /*printlevel=*/0);

  double pobj = 0.0, dobj = 0.0;
  const int code =
      sdp(n, k, w.C, w.a, /*constant_offset=*/0.0, w.constraints, w.byblocks, w.fill, w.X, w.y, w.Z,
          w.cholxinv, w.cholzinv, &pobj, &dobj, w.work1, w.work2, w.work3, w.workvec1, w.workvec2,
          w.workvec3, w.workvec4, w.workvec5, w.workvec6, w.workvec7, w.workvec8, w.diagO, w.bestx,
          w.besty, w.bestz, w.Zi, w.O, w.rhs, w.dZ, w.dX, w.dy, w.dy1, w.Fp,
          /*printlevel=*/0, CsdpParameters(options));

  RawResult out;
  out.library_status = absl::StrCat("csdp ", ReturnCodeName(code));
  out.iterations = -1;
  // Our objective c'x is CSDP's dual objective a'y; its primal tr(C X) is the bound.
  out.primal_objective = dobj;
  out.dual_objective = pobj;
  out.x = Vec(k);
  for (int i = 0; i < k; ++i) out.x(i) = w.y[i + 1];
  // CSDP's X is the equality-form matrix: our multiplier Y.
  for (int l = 0; l < L; ++l) {
    const blockrec& b = w.X.blocks[l + 1];
    const int size = b.blocksize;
    Mat D = Mat::Zero(size, size);
    if (b.blockcategory == DIAG) {
      for (int i = 0; i < size; ++i) D(i, i) = b.data.vec[i + 1];
    } else {
      for (int i = 0; i < size; ++i)
        for (int j = 0; j < size; ++j) D(i, j) = b.data.mat[ijtok(i + 1, j + 1, size)];
    }
    out.dual.push_back(std::move(D));
  }
  switch (code) {
    case 0:
      out.status = SdpStatus::kOptimal;
      break;
    case 1:  // CSDP's primal (our dual) infeasible: our problem is unbounded (if feasible)
      out.status = SdpStatus::kUnbounded;
      break;
    case 2:  // CSDP's dual (our problem) infeasible
      out.status = SdpStatus::kInfeasible;
      break;
    case 3:
      out.status = SdpStatus::kNearOptimal;
      break;
    case 4:
      out.status = SdpStatus::kIterationLimit;
      break;
    default:
      out.status = SdpStatus::kNumericalFailure;
      break;
  }
  return out;
}

}  // namespace alicebench::sdp_internal
