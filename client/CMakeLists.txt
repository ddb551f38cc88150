# alicebench_channel: how a client reaches the service (TLS, the bearer token, the flags): the
# CLI's and the remote worker's (server/alicebench-worker) one way to make a channel.
add_library(alicebench_channel STATIC channel.cc)
target_include_directories(alicebench_channel PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(alicebench_channel
  PUBLIC gRPC::grpc++ CLI11::CLI11 absl::status absl::statusor
  PRIVATE alicebench_common absl::strings)
target_compile_options(alicebench_channel PRIVATE ${ALICEBENCH_WARNINGS})

# alicebench_cli: the CLI's library (report writers, figure, service commands). Protos and gRPC
# only: what it prints comes from the API (GetJob view REPORT, GetCurves), never the engine.
find_package(gRPC CONFIG REQUIRED)  # imported targets are per directory
add_library(alicebench_cli STATIC
  algorithm_select.cc
  command_common.cc
  figure.cc
  progress.cc
  regress_commands.cc
  regress_report.cc
  regress_slot.cc
  report.cc
  service_client.cc
  service_commands.cc
  suite_file.cc
)
target_include_directories(alicebench_cli PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(alicebench_cli
  PUBLIC alicebench_channel alicebench_proto_grpc gRPC::grpc++ CLI11::CLI11 absl::status absl::statusor
         absl::strings absl::time
  PRIVATE nlohmann_json::nlohmann_json absl::str_format tomlplusplus::tomlplusplus)
target_compile_options(alicebench_cli PRIVATE ${ALICEBENCH_WARNINGS})

# alicebench_run: `alicebench run`, the one command that embeds the engine (--local) and the
# server (an in-process ServiceServer), and the engine-side report pieces (local_report.h).
add_library(alicebench_run STATIC
  local_report.cc
  run_command.cc
  service_run.cc
)
target_link_libraries(alicebench_run PUBLIC alicebench_cli alicebench_service alicebench_engine)
target_compile_options(alicebench_run PRIVATE ${ALICEBENCH_WARNINGS})

# The `alicebench` binary: a thin main over the two libraries.
add_executable(alicebench main.cc)
target_link_libraries(alicebench PRIVATE alicebench_run alicebench_cli)
target_compile_options(alicebench PRIVATE ${ALICEBENCH_WARNINGS})
install(TARGETS alicebench RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
