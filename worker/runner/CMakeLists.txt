# alicebench_runner: running trials (one, a block for a task, or an experiment on a TBB pool).
add_library(alicebench_runner STATIC
  runner.cc
)
target_link_libraries(alicebench_runner
  PUBLIC alicebench_experiment
  PRIVATE TBB::tbb)
target_compile_options(alicebench_runner PRIVATE ${ALICEBENCH_WARNINGS})
set_target_properties(alicebench_runner PROPERTIES POSITION_INDEPENDENT_CODE ON)
