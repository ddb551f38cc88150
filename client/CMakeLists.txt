# alicebench_cli: the CLI's library (report writers, commands); main.cc stays thin.
add_library(alicebench_cli STATIC
  progress.cc
  report.cc
  run_command.cc
  service_client.cc
  service_commands.cc
)
target_include_directories(alicebench_cli PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(alicebench_cli
  PUBLIC alicebench_engine
  PUBLIC CLI11::CLI11
  PRIVATE nlohmann_json::nlohmann_json)
target_compile_options(alicebench_cli PRIVATE ${ALICEBENCH_WARNINGS})
# The service commands (gRPC client) and the in-process server of `alicebench run`.
find_package(gRPC CONFIG REQUIRED)  # imported targets are per directory
target_link_libraries(alicebench_cli PUBLIC alicebench_proto_grpc alicebench_service gRPC::grpc++)

# The `alicebench` binary: a thin main over the library.
add_executable(alicebench main.cc)
target_link_libraries(alicebench PRIVATE alicebench_cli)
target_compile_options(alicebench PRIVATE ${ALICEBENCH_WARNINGS})
