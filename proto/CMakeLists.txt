# surlens_proto (SurLens::proto): C++ code generated from proto/surlens/v1/surlens.proto (messages
# and gRPC stubs), compiled without the project's warning flags and included as SYSTEM headers.
find_package(Protobuf REQUIRED)
find_package(gRPC CONFIG QUIET)

# gRPC itself (SurLens::grpc) and the reflection service (SurLens::grpc_reflection, for the daemon
# only: clients that generate their own reflection stubs must not load it twice).
add_library(surlens_grpc_deps INTERFACE)
add_library(surlens_grpc_reflection INTERFACE)
if(gRPC_FOUND)
  target_link_libraries(surlens_grpc_deps INTERFACE gRPC::grpc++)
  target_link_libraries(surlens_grpc_reflection INTERFACE gRPC::grpc++_reflection)
  get_target_property(SURLENS_GRPC_CPP_PLUGIN gRPC::grpc_cpp_plugin LOCATION)
else()
  # No CMake package: pkg-config for grpc++; the reflection library has no .pc file.
  pkg_check_modules(GRPCPP REQUIRED IMPORTED_TARGET grpc++)
  find_library(SURLENS_GRPCPP_REFLECTION grpc++_reflection REQUIRED)
  target_link_libraries(surlens_grpc_deps INTERFACE PkgConfig::GRPCPP)
  target_link_libraries(surlens_grpc_reflection INTERFACE ${SURLENS_GRPCPP_REFLECTION})
  find_program(SURLENS_GRPC_CPP_PLUGIN grpc_cpp_plugin REQUIRED)
endif()
add_library(SurLens::grpc ALIAS surlens_grpc_deps)
add_library(SurLens::grpc_reflection ALIAS surlens_grpc_reflection)
# For code generators elsewhere in the tree (the integration tests' health/reflection clients).
set(SURLENS_GRPC_CPP_PLUGIN ${SURLENS_GRPC_CPP_PLUGIN} CACHE INTERNAL "grpc_cpp_plugin")

set(SURLENS_PROTO_DIR ${CMAKE_CURRENT_SOURCE_DIR})
set(SURLENS_PROTO_OUT ${CMAKE_CURRENT_BINARY_DIR}/gen)
set(SURLENS_PROTO_FILE ${SURLENS_PROTO_DIR}/surlens/v1/surlens.proto)
set(SURLENS_PROTO_SOURCES
  ${SURLENS_PROTO_OUT}/surlens/v1/surlens.pb.cc
  ${SURLENS_PROTO_OUT}/surlens/v1/surlens.grpc.pb.cc)
set(SURLENS_PROTO_HEADERS
  ${SURLENS_PROTO_OUT}/surlens/v1/surlens.pb.h
  ${SURLENS_PROTO_OUT}/surlens/v1/surlens.grpc.pb.h)

add_custom_command(
  OUTPUT ${SURLENS_PROTO_SOURCES} ${SURLENS_PROTO_HEADERS}
  COMMAND ${CMAKE_COMMAND} -E make_directory ${SURLENS_PROTO_OUT}
  COMMAND protobuf::protoc
    --proto_path=${SURLENS_PROTO_DIR}
    --cpp_out=${SURLENS_PROTO_OUT}
    --grpc_out=${SURLENS_PROTO_OUT}
    --plugin=protoc-gen-grpc=${SURLENS_GRPC_CPP_PLUGIN}
    ${SURLENS_PROTO_FILE}
  DEPENDS ${SURLENS_PROTO_FILE} protobuf::protoc
  COMMENT "protoc: surlens/v1/surlens.proto"
  VERBATIM)
add_custom_target(surlens_proto_gen DEPENDS ${SURLENS_PROTO_SOURCES} ${SURLENS_PROTO_HEADERS})

add_library(surlens_proto STATIC ${SURLENS_PROTO_SOURCES})
add_library(SurLens::proto ALIAS surlens_proto)
add_dependencies(surlens_proto surlens_proto_gen)
# Generated code is not ours to keep warning-free: no warning flags, SYSTEM include directory.
target_compile_options(surlens_proto PRIVATE -w)
target_include_directories(surlens_proto SYSTEM PUBLIC $<BUILD_INTERFACE:${SURLENS_PROTO_OUT}>)
target_compile_features(surlens_proto PUBLIC cxx_std_20)
target_link_libraries(surlens_proto PUBLIC protobuf::libprotobuf surlens_grpc_deps)
