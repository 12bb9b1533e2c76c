cmake_minimum_required(VERSION 3.25)
project(SurLens VERSION 0.1.0 LANGUAGES C CXX)

# SurLens: GPU volume rendering service. The CUDA backend is optional; everything else builds
# with the host compiler alone.

option(SURLENS_BUILD_TESTS "Build the unit and integration tests" ON)
option(SURLENS_BUILD_FUZZERS "Build libFuzzer targets (needs clang)" OFF)
option(SURLENS_ENABLE_CUDA "Build the CUDA backend when nvcc is found" ON)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

if(SURLENS_BUILD_FUZZERS)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "SURLENS_BUILD_FUZZERS needs clang (CC=clang CXX=clang++)")
  endif()
  # Instrument everything for coverage and memory errors; fuzz targets add -fsanitize=fuzzer.
  add_compile_options(-fsanitize=address,undefined,fuzzer-no-link -fno-omit-frame-pointer
                      -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()

list(APPEND CMAKE_MODULE_PATH ${PROJECT_SOURCE_DIR}/cmake)
include(SurLensWarnings)
include(SurLensIncludeRoots)

find_package(Threads REQUIRED)
find_package(ZLIB REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(SPNG REQUIRED IMPORTED_TARGET spng)
pkg_check_modules(TURBOJPEG REQUIRED IMPORTED_TARGET libturbojpeg)
find_package(TIFF REQUIRED)
find_package(DCMTK REQUIRED CONFIG)

set(SURLENS_HAVE_CUDA OFF)
if(SURLENS_ENABLE_CUDA)
  include(CheckLanguage)
  check_language(CUDA)
  if(CMAKE_CUDA_COMPILER)
    set(SURLENS_HAVE_CUDA ON)
  endif()
endif()

add_subdirectory(renderer)
if(SURLENS_HAVE_CUDA AND EXISTS ${PROJECT_SOURCE_DIR}/cuda/CMakeLists.txt)
  add_subdirectory(cuda)
endif()
# Run-time backend selection: CPU always, CUDA when built. The one place that knows both, so it
# lives above renderer/ and cuda/ (tests/layout_check.cmake keeps renderer/ from including up).
add_library(surlens_backends STATIC backends/select.cpp)
add_library(SurLens::backends ALIAS surlens_backends)
target_link_libraries(surlens_backends PUBLIC SurLens::renderer PRIVATE SurLens::warnings)
surlens_include_root(surlens_backends backends)
if(TARGET surlens_cuda)
  target_link_libraries(surlens_backends PUBLIC surlens_cuda)
  target_compile_definitions(surlens_backends PRIVATE SURLENS_WITH_CUDA=1)
endif()

add_subdirectory(renderer/cli)
# Scenes, phantoms and samplers shared by the tests and the benchmarks (tests/support/,
# header-only), so that neither includes the other's files.
add_library(surlens_test_support INTERFACE)
add_library(SurLens::test_support ALIAS surlens_test_support)
surlens_include_root(surlens_test_support tests/support INTERFACE)
target_link_libraries(surlens_test_support INTERFACE SurLens::renderer)
add_subdirectory(bench)

option(SURLENS_BUILD_SERVER "Build the daemon (needs gRPC, Protobuf and Boost)" ON)
if(SURLENS_BUILD_SERVER AND EXISTS ${PROJECT_SOURCE_DIR}/server/CMakeLists.txt)
  add_subdirectory(proto)
  add_subdirectory(server)
endif()

if(SURLENS_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
