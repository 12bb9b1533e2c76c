# The CUDA backend (built when nvcc is found). sm_90 code plus PTX for other cards.
if(NOT DEFINED CMAKE_CUDA_ARCHITECTURES)
  set(CMAKE_CUDA_ARCHITECTURES 90)
endif()
enable_language(CUDA)


add_library(surlens_cuda STATIC cuda_renderer.cu cuda_mesh.cu nvjpeg.cpp volume_cache.cpp)
# The mesh kernels repeat the CPU extractor's double arithmetic operation for operation.
set_source_files_properties(cuda_mesh.cu PROPERTIES COMPILE_OPTIONS "--fmad=false")
add_library(SurLens::cuda ALIAS surlens_cuda)
surlens_include_root(surlens_cuda cuda)
find_package(CUDAToolkit REQUIRED)
# The static runtime: the binaries carry no libcudart to the device machine.
target_link_libraries(surlens_cuda PUBLIC SurLens::renderer CUDA::cudart_static ${CMAKE_DL_LIBS})
target_link_libraries(surlens_cuda PRIVATE SurLens::warnings)
target_compile_options(surlens_cuda PRIVATE $<$<COMPILE_LANGUAGE:CUDA>:--expt-relaxed-constexpr -Xcompiler=-Wall>)
# The shared core is C++17 so that nvcc (CUDA17 here: CMake 3.25 knows no CUDA20) compiles it.
set_target_properties(surlens_cuda PROPERTIES CUDA_RUNTIME_LIBRARY Static POSITION_INDEPENDENT_CODE ON
  CUDA_STANDARD 17 CUDA_STANDARD_REQUIRED ON)
