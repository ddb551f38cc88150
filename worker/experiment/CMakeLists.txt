# alicebench_experiment: a validated spec and what is derived from it once per job (schedules,
# J*, checkpoints, the Dean prime), and the registry of algorithms it builds its slots from.
add_library(alicebench_experiment STATIC
  algorithms.cc
  experiment.cc
  prime.cc
)
target_link_libraries(alicebench_experiment
  PUBLIC alicebench_model alicebench_controllers alicebench_dean
  PRIVATE alicebench_solvers alicebench_common absl::strings)
target_compile_options(alicebench_experiment PRIVATE ${ALICEBENCH_WARNINGS})
set_target_properties(alicebench_experiment PROPERTIES POSITION_INDEPENDENT_CODE ON)
