# alicebench_regress_speed: the regression benchmarks' speed tier (issue 13): a cell's speed
# verdict from per-block CPU times (speed.cc) and level changes over its history
# (changepoint.cc). Pure computation on the statistics room: no store, no gRPC.
add_library(alicebench_regress_speed STATIC
  changepoint.cc
  speed.cc
)
target_include_directories(alicebench_regress_speed PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(alicebench_regress_speed
  PUBLIC alicebench_stats absl::statusor
  PRIVATE alicebench_common absl::strings absl::str_format)
target_compile_options(alicebench_regress_speed PRIVATE ${ALICEBENCH_WARNINGS})
set_target_properties(alicebench_regress_speed PROPERTIES POSITION_INDEPENDENT_CODE ON)
