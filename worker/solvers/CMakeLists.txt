# alicebench_solvers: the numerical kernels, on Eigen matrices only (no protobuf): the Riccati
# and Lyapunov solvers, Alice's per-step program, the SDP wrapper over CSDP and SDPA, and the
# robust SLS syntheses.
add_library(alicebench_solvers STATIC
  alice_solver.cc
  riccati.cc
  sdp.cc
  sdp_csdp.cc
  sdp_sdpa.cc
  sls_synthesis.cc
)
target_link_libraries(alicebench_solvers
  PUBLIC alicebench_linalg absl::status absl::statusor
  PRIVATE alicebench_common absl::strings)
target_compile_options(alicebench_solvers PRIVATE ${ALICEBENCH_WARNINGS})
set_target_properties(alicebench_solvers PROPERTIES POSITION_INDEPENDENT_CODE ON)

# The SDP libraries of the robust Dean baselines (sdp.h, docs/sdp-solvers.md): CSDP from
# libsdp-dev; SDPA from libsdpa-dev, which ships only a static libsdpa.a built against the
# sequential MUMPS (libmumps-seq-dev) and a BLAS/LAPACK.
find_library(ALICEBENCH_CSDP_LIBRARY NAMES sdp REQUIRED)
find_library(ALICEBENCH_SDPA_LIBRARY NAMES libsdpa.a sdpa PATHS /usr/lib REQUIRED)
find_library(ALICEBENCH_DMUMPS_SEQ_LIBRARY NAMES dmumps_seq REQUIRED)
find_library(ALICEBENCH_MUMPS_COMMON_SEQ_LIBRARY NAMES mumps_common_seq REQUIRED)
find_library(ALICEBENCH_MPISEQ_SEQ_LIBRARY NAMES mpiseq_seq REQUIRED)
find_package(LAPACK REQUIRED)
find_package(Threads REQUIRED)
target_link_libraries(alicebench_solvers PRIVATE
  ${ALICEBENCH_SDPA_LIBRARY} ${ALICEBENCH_DMUMPS_SEQ_LIBRARY} ${ALICEBENCH_MUMPS_COMMON_SEQ_LIBRARY}
  ${ALICEBENCH_MPISEQ_SEQ_LIBRARY} ${ALICEBENCH_CSDP_LIBRARY} LAPACK::LAPACK Threads::Threads)
