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
