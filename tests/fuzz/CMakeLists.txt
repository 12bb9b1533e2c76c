# libFuzzer targets, one per reader: tests/fuzz/NAME_fuzz.cpp. Configure with clang and
# -DSURLENS_BUILD_FUZZERS=ON (scripts/fuzz.sh does). The targets link only the readers (compiled
# here with the sanitizers), so a fuzz build does not compile the renderer.
file(GLOB SURLENS_IO_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/renderer/io/*.cpp)
add_library(surlens_io_fuzz STATIC ${SURLENS_IO_SOURCES} ${PROJECT_SOURCE_DIR}/renderer/volume.cpp
            ${PROJECT_SOURCE_DIR}/renderer/error.cpp ${PROJECT_SOURCE_DIR}/renderer/cores.cpp)
target_include_directories(surlens_io_fuzz PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(surlens_io_fuzz PUBLIC ZLIB::ZLIB PkgConfig::SPNG PkgConfig::TURBOJPEG TIFF::TIFF
  DCMTK::dcmdata DCMTK::dcmimgle DCMTK::dcmimage DCMTK::dcmjpeg DCMTK::dcmjpls)

file(GLOB SURLENS_FUZZERS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_fuzz.cpp)
foreach(src ${SURLENS_FUZZERS})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE surlens_io_fuzz)
  target_link_options(${name} PRIVATE -fsanitize=fuzzer)
endforeach()
