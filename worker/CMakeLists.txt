# alicebench_common: the few helpers every layer shares (one hash, one pair of status macros,
# one clock). Header-only; server/ and client/ reach it through the engine's include path.
add_library(alicebench_common INTERFACE)
target_include_directories(alicebench_common INTERFACE ${PROJECT_SOURCE_DIR})
target_link_libraries(alicebench_common INTERFACE absl::status absl::statusor)

# alicebench_engine: the trial engine. No gRPC and no SQLite in here (protobuf messages only).
add_library(alicebench_engine STATIC
  controllers/alice.cc
  solvers/alice_solver.cc
  experiment/algorithms.cc
  analysis/curves.cc
  controllers/dean/dean_protocol.cc
  controllers/dean/estimation.cc
  experiment/experiment.cc
  controllers/dean/nominal.cc
  model/numpy_random.cc
  controllers/dean/ofu.cc
  model/quote.cc
  solvers/riccati.cc
  model/rng.cc
  runner/runner.cc
  solvers/sdp.cc
  solvers/sdp_csdp.cc
  solvers/sdp_sdpa.cc
  solvers/sls_synthesis.cc
  model/spec_io.cc
  analysis/stats.cc
  model/trial.cc
  controllers/dean/ts.cc
  model/validate.cc
)
# numpy's legacy generator is replayed bit for bit: no fused multiply-adds there (numpy's own
# build for the baseline ISA has none), whatever -march a developer passes.
set_source_files_properties(model/numpy_random.cc PROPERTIES COMPILE_OPTIONS -ffp-contract=off)
target_include_directories(alicebench_engine PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(alicebench_engine
  PUBLIC alicebench_common alicebench_proto Eigen3::Eigen TBB::tbb absl::status absl::statusor absl::strings
  PRIVATE nlohmann_json::nlohmann_json tomlplusplus::tomlplusplus)
target_compile_options(alicebench_engine PRIVATE ${ALICEBENCH_WARNINGS})
set_target_properties(alicebench_engine PROPERTIES POSITION_INDEPENDENT_CODE ON)

# The SDP libraries of the robust Dean baselines (worker/solvers/sdp.h, docs/sdp-solvers.md): CSDP from
# libsdp-dev; SDPA from libsdpa-dev, which ships only a static libsdpa.a built against the
# sequential MUMPS (libmumps-seq-dev) and a BLAS/LAPACK.
find_library(ALICEBENCH_CSDP_LIBRARY NAMES sdp REQUIRED)
find_library(ALICEBENCH_SDPA_LIBRARY NAMES libsdpa.a sdpa PATHS /usr/lib REQUIRED)
find_library(ALICEBENCH_DMUMPS_SEQ_LIBRARY NAMES dmumps_seq REQUIRED)
find_library(ALICEBENCH_MUMPS_COMMON_SEQ_LIBRARY NAMES mumps_common_seq REQUIRED)
find_library(ALICEBENCH_MPISEQ_SEQ_LIBRARY NAMES mpiseq_seq REQUIRED)
find_package(LAPACK REQUIRED)
find_package(Threads REQUIRED)
target_link_libraries(alicebench_engine PRIVATE
  ${ALICEBENCH_SDPA_LIBRARY} ${ALICEBENCH_DMUMPS_SEQ_LIBRARY} ${ALICEBENCH_MUMPS_COMMON_SEQ_LIBRARY}
  ${ALICEBENCH_MPISEQ_SEQ_LIBRARY} ${ALICEBENCH_CSDP_LIBRARY} LAPACK::LAPACK Threads::Threads)
