# alicebench_service: the service library (store, job manager, gRPC service); the
# alicebench-server binary links it. One source per line (several people edit this list).
find_package(SQLite3 REQUIRED)
find_package(gRPC CONFIG REQUIRED)  # imported targets are per directory
find_package(OpenSSL REQUIRED)  # libcrypto: SHA-256 of the bearer tokens (auth.cc)

add_library(alicebench_service STATIC
  auth.cc
  page_token.cc
  regress_api.cc
  regress_compare.cc
  regress_runs.cc
  regress_store.cc
  sqlite.cc
  store.cc
  store_writer.cc
  trial_codec.cc
  compacted.cc
  config.cc
  errors.cc
  fingerprint.cc
  job_api.cc
  job_filter.cc
  job_manager.cc
  report_info.cc
  results.cc
  results_api.cc
  results_cache.cc
  retention.cc
  server.cc
  task_queue.cc
  watch_hub.cc
  workers_service.cc
)
target_include_directories(alicebench_service PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(alicebench_service
  PUBLIC alicebench_engine absl::status absl::statusor absl::strings
  PRIVATE SQLite::SQLite3)
# The service half (job manager, gRPC, config): gRPC, reflection, TOML.
target_link_libraries(alicebench_service
  PUBLIC alicebench_proto_grpc gRPC::grpc++ absl::time TBB::tbb
  PRIVATE gRPC::grpc++_reflection tomlplusplus::tomlplusplus nlohmann_json::nlohmann_json
          absl::str_format OpenSSL::Crypto)
# The code version stored with every job: the project version and, when built from a git
# checkout, the commit (read at configure time; re-run cmake to refresh it).
execute_process(COMMAND git -C ${PROJECT_SOURCE_DIR} rev-parse --short=12 HEAD
                OUTPUT_VARIABLE _ab_git_rev OUTPUT_STRIP_TRAILING_WHITESPACE
                ERROR_QUIET RESULT_VARIABLE _ab_git_rc)
if(_ab_git_rc EQUAL 0 AND _ab_git_rev)
  set(ALICEBENCH_CODE_VERSION "${PROJECT_VERSION}+g${_ab_git_rev}")
else()
  set(ALICEBENCH_CODE_VERSION "${PROJECT_VERSION}")
endif()
set_source_files_properties(job_manager.cc PROPERTIES
  COMPILE_DEFINITIONS ALICEBENCH_CODE_VERSION="${ALICEBENCH_CODE_VERSION}")

# The platform fingerprint of a regression run (fingerprint.h): the compile flags of this build
# and the SDPA library it linked statically.
string(TOUPPER "${CMAKE_BUILD_TYPE}" _ab_build_type)
string(STRIP "${CMAKE_CXX_FLAGS} ${CMAKE_CXX_FLAGS_${_ab_build_type}}" _ab_cxx_flags)
set_source_files_properties(fingerprint.cc PROPERTIES COMPILE_DEFINITIONS
  "ALICEBENCH_CXX_FLAGS=\"${CMAKE_BUILD_TYPE}: ${_ab_cxx_flags}\";ALICEBENCH_SDPA_LIBRARY=\"${ALICEBENCH_SDPA_LIBRARY}\"")

add_executable(alicebench-server main.cc)
target_link_libraries(alicebench-server PRIVATE alicebench_service CLI11::CLI11)
target_compile_options(alicebench-server PRIVATE ${ALICEBENCH_WARNINGS})
install(TARGETS alicebench-server RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
target_compile_options(alicebench_service PRIVATE ${ALICEBENCH_WARNINGS})
set_target_properties(alicebench_service PROPERTIES POSITION_INDEPENDENT_CODE ON)

# alicebench-worker: a remote worker that leases tasks from a server (docs/scale-out.md).
add_executable(alicebench-worker workers_main.cc workers_agent.cc)
target_link_libraries(alicebench-worker PRIVATE alicebench_service alicebench_channel CLI11::CLI11)
target_compile_options(alicebench-worker PRIVATE ${ALICEBENCH_WARNINGS})
install(TARGETS alicebench-worker RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
