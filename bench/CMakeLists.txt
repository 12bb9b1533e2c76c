# Benchmarks: the VTK peer scene, the speed/accuracy grid.
add_executable(surlens-peer-scene peer_scene.cpp)
target_link_libraries(surlens-peer-scene PRIVATE SurLens::renderer SurLens::warnings)

if(TARGET surlens_cuda)
  add_executable(surlens-gpu-bench gpu_bench.cpp)
  target_link_libraries(surlens-gpu-bench PRIVATE SurLens::backends SurLens::warnings)
endif()

# The speed/accuracy grid: results.csv + speed_accuracy.svg (docs/ACCURACY.md).
add_executable(surlens-bench surlens_bench.cpp)
target_link_libraries(surlens-bench PRIVATE SurLens::backends SurLens::warnings SurLens::fast)
