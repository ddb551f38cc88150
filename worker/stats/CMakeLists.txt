# alicebench_stats: statistics across trials (SPEC section 6): quantiles, intervals, tests. The
# Dean baselines' bootstrap uses its quantile; curves and the server's results use the rest;
# shift.cc (Hodges-Lehmann) serves the regression benchmarks' speed tier.
add_library(alicebench_stats STATIC
  stats.cc
  paired.cc
  shift.cc
)
target_include_directories(alicebench_stats PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(alicebench_stats PUBLIC absl::statusor PRIVATE alicebench_model alicebench_common)
target_compile_options(alicebench_stats PRIVATE ${ALICEBENCH_WARNINGS})
set_target_properties(alicebench_stats PROPERTIES POSITION_INDEPENDENT_CODE ON)
