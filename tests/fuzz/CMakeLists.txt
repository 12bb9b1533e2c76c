# libFuzzer targets, one per reader: tests/fuzz/NAME_fuzz.cpp. Configure with clang and
# -DSURLENS_BUILD_FUZZERS=ON (scripts/fuzz.sh does).
file(GLOB SURLENS_FUZZERS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_fuzz.cpp)
foreach(src ${SURLENS_FUZZERS})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE SurLens::renderer)
  target_link_options(${name} PRIVATE -fsanitize=fuzzer)
endforeach()
