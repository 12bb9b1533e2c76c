# Warnings and optimisation as INTERFACE targets, linked per target (no global flags).
add_library(surlens_warnings INTERFACE)
add_library(SurLens::warnings ALIAS surlens_warnings)
target_compile_options(surlens_warnings INTERFACE
  $<$<COMPILE_LANGUAGE:CXX>:-Wall -Wextra -Wpedantic -Wshadow -Wconversion -Wno-sign-conversion
  -Wnon-virtual-dtor -Woverloaded-virtual>)

add_library(surlens_fast INTERFACE)
add_library(SurLens::fast ALIAS surlens_fast)
# Hot loops of the CPU backend: vectorise, no errno on math, keep IEEE semantics (NaN checks matter).
target_compile_options(surlens_fast INTERFACE $<$<AND:$<COMPILE_LANGUAGE:CXX>,$<CONFIG:Release>>:-O3 -fno-math-errno>)
