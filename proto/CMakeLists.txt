# alicebench_proto: the messages (protobuf only; the engine links this and nothing of gRPC).
set(_proto_files ${CMAKE_CURRENT_SOURCE_DIR}/alicebench/v1/spec.proto)
set(_gen_dir ${CMAKE_CURRENT_BINARY_DIR})
set(_srcs)
foreach(_p ${_proto_files})
  file(RELATIVE_PATH _rel ${CMAKE_CURRENT_SOURCE_DIR} ${_p})
  string(REGEX REPLACE "\\.proto$" "" _base ${_rel})
  list(APPEND _srcs ${_gen_dir}/${_base}.pb.cc ${_gen_dir}/${_base}.pb.h)
  add_custom_command(
    OUTPUT ${_gen_dir}/${_base}.pb.cc ${_gen_dir}/${_base}.pb.h
    COMMAND protobuf::protoc --cpp_out=${_gen_dir} -I ${CMAKE_CURRENT_SOURCE_DIR} ${_p}
    DEPENDS ${_p} protobuf::protoc
    COMMENT "protoc ${_rel}")
endforeach()
add_library(alicebench_proto STATIC ${_srcs})
target_include_directories(alicebench_proto PUBLIC ${_gen_dir})
target_link_libraries(alicebench_proto PUBLIC protobuf::libprotobuf)
set_target_properties(alicebench_proto PROPERTIES POSITION_INDEPENDENT_CODE ON)
