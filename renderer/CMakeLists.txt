# surlens_renderer: the domain model, file I/O, the shared core, the CPU backend, image encoding,
# metrics and meshes. Plain C++: no CUDA, no network, no generated proto code.
file(GLOB SURLENS_RENDERER_SOURCES CONFIGURE_DEPENDS
  ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/io/*.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/mesh/*.cpp)
add_library(surlens_renderer STATIC ${SURLENS_RENDERER_SOURCES})
add_library(SurLens::renderer ALIAS surlens_renderer)
surlens_include_root(surlens_renderer renderer)
# C++20 comes from CMAKE_CXX_STANDARD (a PUBLIC cxx_std_20 would ask nvcc for CUDA20, which CMake 3.25 cannot).
target_link_libraries(surlens_renderer
  PUBLIC Threads::Threads
  PRIVATE SurLens::warnings SurLens::fast ZLIB::ZLIB PkgConfig::SPNG PkgConfig::TURBOJPEG TIFF::TIFF
          DCMTK::dcmdata DCMTK::dcmimgle DCMTK::dcmimage DCMTK::dcmjpeg DCMTK::dcmjpls)
