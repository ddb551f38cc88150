# The trial engine, in rooms (one target per folder). No gRPC and no SQLite in any of them
# (protobuf messages only). Dependencies run one way, from the bottom up:
#   regress               (regression benchmarks: a cell's verdict, its speed, change points)
#   runner, analysis
#   experiment            (the Experiment, the Dean prime, the registry of algorithms)
#   controllers/dean      (the Dean baselines)
#   controllers           (the interface, alice, optimal)
#   stats                 (statistics across trials)
#   model, solvers        (spec and records; numerical kernels on Eigen only)
#   common, linalg
add_subdirectory(common)

# alicebench_linalg: worker/linalg.h, the Eigen types every room uses.
add_library(alicebench_linalg INTERFACE)
target_include_directories(alicebench_linalg INTERFACE ${PROJECT_SOURCE_DIR})
target_link_libraries(alicebench_linalg INTERFACE Eigen3::Eigen)

add_subdirectory(solvers)
add_subdirectory(model)
add_subdirectory(stats)
add_subdirectory(controllers)
add_subdirectory(experiment)
add_subdirectory(runner)
add_subdirectory(analysis)
add_subdirectory(regress)

# alicebench_engine: the whole engine, for server/, client/, bench/ and tests/.
add_library(alicebench_engine INTERFACE)
target_link_libraries(alicebench_engine INTERFACE
  alicebench_common alicebench_linalg alicebench_solvers alicebench_model alicebench_controllers
  alicebench_stats alicebench_dean alicebench_experiment alicebench_runner alicebench_analysis
  alicebench_regress
  alicebench_proto TBB::tbb absl::status absl::statusor absl::strings)
