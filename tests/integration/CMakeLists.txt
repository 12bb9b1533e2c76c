# Integration tests: each starts the real surlens-server binary on free ports with a scratch state
# folder and data root = ${SURLENS_DATA_DIR}, and talks to it with real clients (gRPC C++ stubs,
# Beast HTTP and WebSocket). CTest label "integration".
if(NOT TARGET surlens-server)
  message(STATUS "integration tests: skipped (SURLENS_BUILD_SERVER is off)")
  return()
endif()
find_package(Boost 1.81 REQUIRED)
find_package(Protobuf REQUIRED)
find_package(OpenSSL REQUIRED)

# Clients for the standard health and reflection services (Debian ships no generated code).
set(SURLENS_ITEST_PROTO_DIR ${CMAKE_CURRENT_SOURCE_DIR}/proto)
set(SURLENS_ITEST_GEN ${CMAKE_CURRENT_BINARY_DIR}/gen)
set(SURLENS_ITEST_PROTOS grpc/health/v1/health grpc/reflection/v1alpha/reflection)
set(SURLENS_ITEST_GEN_SOURCES)
foreach(p ${SURLENS_ITEST_PROTOS})
  list(APPEND SURLENS_ITEST_GEN_SOURCES ${SURLENS_ITEST_GEN}/${p}.pb.cc ${SURLENS_ITEST_GEN}/${p}.grpc.pb.cc)
  add_custom_command(
    OUTPUT ${SURLENS_ITEST_GEN}/${p}.pb.cc ${SURLENS_ITEST_GEN}/${p}.pb.h
           ${SURLENS_ITEST_GEN}/${p}.grpc.pb.cc ${SURLENS_ITEST_GEN}/${p}.grpc.pb.h
    COMMAND ${CMAKE_COMMAND} -E make_directory ${SURLENS_ITEST_GEN}
    COMMAND protobuf::protoc --proto_path=${SURLENS_ITEST_PROTO_DIR}
      --cpp_out=${SURLENS_ITEST_GEN} --grpc_out=${SURLENS_ITEST_GEN}
      --plugin=protoc-gen-grpc=${SURLENS_GRPC_CPP_PLUGIN}
      ${SURLENS_ITEST_PROTO_DIR}/${p}.proto
    DEPENDS ${SURLENS_ITEST_PROTO_DIR}/${p}.proto protobuf::protoc
    COMMENT "protoc (tests): ${p}.proto"
    VERBATIM)
endforeach()
add_library(surlens_itest_proto STATIC ${SURLENS_ITEST_GEN_SOURCES})
target_compile_options(surlens_itest_proto PRIVATE -w)
target_include_directories(surlens_itest_proto SYSTEM PUBLIC ${SURLENS_ITEST_GEN})
target_link_libraries(surlens_itest_proto PUBLIC SurLens::proto)

# Shared harness: spawning the daemon, HTTP/WebSocket clients, helpers.
add_library(surlens_itest_harness STATIC harness.cpp orthanc.cpp)
target_include_directories(surlens_itest_harness PUBLIC ${PROJECT_SOURCE_DIR})
target_include_directories(surlens_itest_harness SYSTEM PUBLIC ${Boost_INCLUDE_DIRS})
target_compile_definitions(surlens_itest_harness PUBLIC
  SURLENS_DATA_DIR="${SURLENS_DATA_DIR}"
  SURLENS_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  SURLENS_BINARY_DIR="${PROJECT_BINARY_DIR}"
  SURLENS_SERVER_BIN="$<TARGET_FILE:surlens-server>"
  BOOST_ASIO_NO_DEPRECATED)
target_link_libraries(surlens_itest_harness
  PUBLIC surlens_itest_proto SurLens::renderer GTest::gtest OpenSSL::SSL OpenSSL::Crypto
         Threads::Threads
  PRIVATE SurLens::warnings)

file(GLOB SURLENS_INTEGRATION_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_test.cpp)
foreach(src ${SURLENS_INTEGRATION_TESTS})
  get_filename_component(name ${src} NAME_WE)
  set(target integration_${name})
  add_executable(${target} ${src})
  target_link_libraries(${target} PRIVATE surlens_itest_harness SurLens::warnings GTest::gtest_main)
  add_dependencies(${target} surlens-server)
  gtest_discover_tests(${target} DISCOVERY_MODE PRE_TEST
    PROPERTIES LABELS integration TIMEOUT 120)
endforeach()

# The PACS tests also drive the daemon's own multipart parser and DICOMweb client directly.
target_link_libraries(integration_pacs_query_test PRIVATE SurLens::server)

# surlens-loadgen (bench/) against the real daemon: the test runs the built tool.
if(TARGET surlens-loadgen)
  target_compile_definitions(integration_loadgen_test PRIVATE
    SURLENS_LOADGEN_BIN="$<TARGET_FILE:surlens-loadgen>")
  add_dependencies(integration_loadgen_test surlens-loadgen)
endif()
