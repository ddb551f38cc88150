# alicebench_analysis: the quantile curves across trials, one code path for the local runner and
# the server's GetCurves.
add_library(alicebench_analysis STATIC
  curves.cc
)
target_link_libraries(alicebench_analysis
  PUBLIC alicebench_experiment alicebench_stats absl::statusor
  PRIVATE alicebench_common absl::strings)
target_compile_options(alicebench_analysis PRIVATE ${ALICEBENCH_WARNINGS})
set_target_properties(alicebench_analysis PROPERTIES POSITION_INDEPENDENT_CODE ON)
