# Warnings and optimisation as INTERFACE targets, linked per target (no global flags).
add_library(surlens_warnings INTERFACE)
add_library(SurLens::warnings ALIAS surlens_warnings)
target_compile_options(surlens_warnings INTERFACE
  $<$<COMPILE_LANGUAGE:CXX>:-Wall -Wextra -Wpedantic -Wshadow -Wconversion -Wno-sign-conversion
  -Wnon-virtual-dtor -Woverloaded-virtual>)

# The CPU backend's instruction set: x86-64-v3 (AVX2, FMA; every x86 server since 2013) measured
# 25 % faster than baseline x86-64 on the peer scene. Set SURLENS_CPU_ARCH to "" for a baseline build.
set(SURLENS_CPU_ARCH "x86-64-v3" CACHE STRING "-march for the CPU backend's hot code (empty: compiler default)")
add_library(surlens_fast INTERFACE)
add_library(SurLens::fast ALIAS surlens_fast)
# Hot loops of the CPU backend: vectorise, no errno on math, keep IEEE semantics (NaN checks matter).
target_compile_options(surlens_fast INTERFACE $<$<AND:$<COMPILE_LANGUAGE:CXX>,$<CONFIG:Release>>:-O3 -fno-math-errno>)
if(SURLENS_CPU_ARCH AND CMAKE_SYSTEM_PROCESSOR MATCHES "x86_64|AMD64")
  target_compile_options(surlens_fast INTERFACE $<$<COMPILE_LANGUAGE:CXX>:-march=${SURLENS_CPU_ARCH}>)
endif()

# SURLENS_WERROR: warnings fail the build (CI turns it on: .ci/run).
option(SURLENS_WERROR "Treat compiler warnings as errors" OFF)
if(SURLENS_WERROR)
  target_compile_options(surlens_warnings INTERFACE $<$<COMPILE_LANGUAGE:CXX>:-Werror>)
endif()

# SURLENS_SANITIZE: "address" (with undefined), "thread" or "undefined" instruments every C++
# target of the build, daemon and tests alike, in a build folder of its own:
#   cmake -S . -B build-tsan -G Ninja -DSURLENS_SANITIZE=thread -DCMAKE_BUILD_TYPE=RelWithDebInfo
#   cmake --build build-tsan && ctest --test-dir build-tsan -L integration
# The CUDA code and the system libraries (gRPC, Protobuf) are not instrumented.
set(SURLENS_SANITIZE "" CACHE STRING "Sanitizer build: address, thread, undefined (empty: none)")
if(SURLENS_SANITIZE)
  if(SURLENS_SANITIZE STREQUAL "address")
    set(surlens_sanitize_flags -fsanitize=address,undefined -fno-sanitize-recover=undefined)
  elseif(SURLENS_SANITIZE STREQUAL "thread")
    set(surlens_sanitize_flags -fsanitize=thread)
  elseif(SURLENS_SANITIZE STREQUAL "undefined")
    set(surlens_sanitize_flags -fsanitize=undefined -fno-sanitize-recover=undefined)
  else()
    message(FATAL_ERROR "SURLENS_SANITIZE: give address, thread or undefined (got '${SURLENS_SANITIZE}')")
  endif()
  foreach(flag ${surlens_sanitize_flags} -fno-omit-frame-pointer)
    add_compile_options($<$<COMPILE_LANGUAGE:CXX>:${flag}>)
  endforeach()
  add_link_options(${surlens_sanitize_flags})
endif()
