# alicebench_regress: the regression benchmarks' pure computation (issue 13), over trial results
# and the statistics room; no store, no gRPC.
#   verdict.cc      a cell's tiers 1 and 2: digests, the first difference, paired statistics and
#                   the verdict rules
#   speed.cc        a cell's speed tier from per-block CPU times
#   changepoint.cc  level changes over a cell's history
add_library(alicebench_regress STATIC
  changepoint.cc
  speed.cc
  verdict.cc
)
target_include_directories(alicebench_regress PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(alicebench_regress
  PUBLIC alicebench_analysis alicebench_experiment alicebench_model alicebench_stats absl::statusor
  PRIVATE alicebench_common absl::strings absl::str_format)
target_compile_options(alicebench_regress PRIVATE ${ALICEBENCH_WARNINGS})
set_target_properties(alicebench_regress PROPERTIES POSITION_INDEPENDENT_CODE ON)
