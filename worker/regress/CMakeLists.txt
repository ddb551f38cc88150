# alicebench_regress: the verdict of a regression cell (issue 13, tiers 1 and 2): digests, the
# first difference, paired statistics and the verdict rules. Pure computation over trial results.
add_library(alicebench_regress STATIC
  verdict.cc
)
target_link_libraries(alicebench_regress
  PUBLIC alicebench_analysis alicebench_experiment alicebench_model absl::statusor
  PRIVATE alicebench_stats alicebench_common absl::strings absl::str_format)
target_compile_options(alicebench_regress PRIVATE ${ALICEBENCH_WARNINGS})
set_target_properties(alicebench_regress PROPERTIES POSITION_INDEPENDENT_CODE ON)
