# Benchmarks: the VTK peer scene, the speed/accuracy grid, and surlens-loadgen (streamed frames of
# a running daemon under N WebSocket sessions: docs/BENCHMARKS.md, "Streamed frames").
add_executable(surlens-peer-scene peer_scene.cpp)
target_link_libraries(surlens-peer-scene PRIVATE SurLens::renderer SurLens::warnings)

if(TARGET surlens_cuda)
  add_executable(surlens-gpu-bench gpu_bench.cpp)
  target_link_libraries(surlens-gpu-bench PRIVATE SurLens::backends SurLens::warnings)
endif()

# The speed/accuracy grid: results.csv + speed_accuracy.svg (docs/ACCURACY.md).
add_executable(surlens-bench surlens_bench.cpp bench_options.cpp bench_settings.cpp bench_run.cpp
                             bench_metrics.cpp bench_output.cpp bench_summary.cpp)
target_link_libraries(surlens-bench PRIVATE SurLens::backends SurLens::test_support SurLens::warnings
                                            SurLens::fast)
surlens_include_root(surlens-bench bench PRIVATE)

# surlens-loadgen: a load generator for the daemon's /ws (docs/PROTOCOL.md). It speaks the wire
# protocol with Beast and Boost.JSON (header-only) and links neither the server nor the protos;
# the renderer library gives it the PNG/JPEG decoders and the bilinear resize with which it
# compares the last interactive frame with the still (interactive_vs_still).
find_package(Boost 1.81 QUIET)
if(Boost_FOUND)
  add_executable(surlens-loadgen loadgen.cpp)
  surlens_include_root(surlens-loadgen bench PRIVATE)
  # Boost headers as SYSTEM: Beast/Asio/JSON are not warning-clean under -Wconversion -Wshadow.
  target_include_directories(surlens-loadgen SYSTEM PRIVATE ${Boost_INCLUDE_DIRS})
  target_compile_definitions(surlens-loadgen PRIVATE BOOST_ASIO_NO_DEPRECATED
                                                     BOOST_BEAST_USE_STD_STRING_VIEW)
  target_link_libraries(surlens-loadgen PRIVATE Threads::Threads SurLens::renderer
                                                SurLens::warnings)
else()
  message(STATUS "surlens-loadgen: skipped (Boost 1.81 not found)")
endif()
