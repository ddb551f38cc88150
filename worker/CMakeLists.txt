# alicebench_engine: the trial engine. No gRPC and no SQLite in here (protobuf messages only).
add_library(alicebench_engine STATIC
  trial.cc
)
target_include_directories(alicebench_engine PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(alicebench_engine
  PUBLIC alicebench_proto Eigen3::Eigen TBB::tbb absl::status absl::statusor absl::strings
  PRIVATE nlohmann_json::nlohmann_json tomlplusplus::tomlplusplus)
target_compile_options(alicebench_engine PRIVATE ${ALICEBENCH_WARNINGS})
set_target_properties(alicebench_engine PROPERTIES POSITION_INDEPENDENT_CODE ON)
