# alicebench_proto: the messages (protobuf only; the engine links this and nothing of gRPC).
set(_proto_files
  ${CMAKE_CURRENT_SOURCE_DIR}/alicebench/v1/spec.proto
  ${CMAKE_CURRENT_SOURCE_DIR}/alicebench/v1/rpc_status.proto
  ${CMAKE_CURRENT_SOURCE_DIR}/alicebench/v1/service.proto
  ${CMAKE_CURRENT_SOURCE_DIR}/alicebench/v1/regress.proto
  ${CMAKE_CURRENT_SOURCE_DIR}/alicebench/v1/workers.proto
)
set(_gen_dir ${CMAKE_CURRENT_BINARY_DIR})
set(_srcs)
foreach(_p ${_proto_files})
  file(RELATIVE_PATH _rel ${CMAKE_CURRENT_SOURCE_DIR} ${_p})
  string(REGEX REPLACE "\\.proto$" "" _base ${_rel})
  list(APPEND _srcs ${_gen_dir}/${_base}.pb.cc ${_gen_dir}/${_base}.pb.h)
  add_custom_command(
    OUTPUT ${_gen_dir}/${_base}.pb.cc ${_gen_dir}/${_base}.pb.h
    COMMAND protobuf::protoc --cpp_out=${_gen_dir} -I ${CMAKE_CURRENT_SOURCE_DIR} ${_p}
    DEPENDS ${_proto_files} protobuf::protoc
    COMMENT "protoc ${_rel}")
endforeach()
add_library(alicebench_proto STATIC ${_srcs})
target_include_directories(alicebench_proto PUBLIC ${_gen_dir})
target_link_libraries(alicebench_proto PUBLIC protobuf::libprotobuf)
set_target_properties(alicebench_proto PROPERTIES POSITION_INDEPENDENT_CODE ON)

# alicebench_api_job_state: alicebench/v1/job_state.h, what the API's job states mean (IsTerminal)
# to a client, and alicebench/v1/regress_limits.h, the Regress limits client and server share.
add_library(alicebench_api_job_state INTERFACE)
target_include_directories(alicebench_api_job_state INTERFACE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(alicebench_api_job_state INTERFACE alicebench_proto)

# alicebench_proto_grpc: the gRPC stubs of service.proto, regress.proto and workers.proto (server and client
# only; the engine never links gRPC). Debian's gRPC ships a CMake config (libgrpc-dev,
# libgrpc++-dev and protobuf-compiler-grpc must all be installed for find_package to succeed).
find_package(gRPC CONFIG REQUIRED)
set(_grpc_srcs)
foreach(_svc service regress workers)
  set(_grpc_proto ${CMAKE_CURRENT_SOURCE_DIR}/alicebench/v1/${_svc}.proto)
  set(_svc_srcs ${_gen_dir}/alicebench/v1/${_svc}.grpc.pb.cc ${_gen_dir}/alicebench/v1/${_svc}.grpc.pb.h)
  list(APPEND _grpc_srcs ${_svc_srcs})
  add_custom_command(
    OUTPUT ${_svc_srcs}
    COMMAND protobuf::protoc --grpc_out=${_gen_dir} -I ${CMAKE_CURRENT_SOURCE_DIR}
            --plugin=protoc-gen-grpc=$<TARGET_FILE:gRPC::grpc_cpp_plugin> ${_grpc_proto}
    DEPENDS ${_proto_files} protobuf::protoc gRPC::grpc_cpp_plugin
    COMMENT "grpc_cpp_plugin ${_svc}.proto")
endforeach()
add_library(alicebench_proto_grpc STATIC ${_grpc_srcs})
target_link_libraries(alicebench_proto_grpc PUBLIC alicebench_proto alicebench_api_job_state gRPC::grpc++)
set_target_properties(alicebench_proto_grpc PROPERTIES POSITION_INDEPENDENT_CODE ON)
