# Unit tests: every tests/unit/NAME_test.cpp is one GoogleTest binary; its cases become CTest tests.
# Tests read real data from ${SURLENS_DATA_DIR} (scripts/setup.sh fetches it): missing data fails.
find_package(GTest REQUIRED)
include(GoogleTest)
set(SURLENS_DATA_DIR ${PROJECT_SOURCE_DIR}/data CACHE PATH "Folder with the demo and test data")

function(surlens_add_test name)
  add_executable(${name} ${ARGN})
  target_link_libraries(${name} PRIVATE SurLens::backends SurLens::warnings GTest::gtest_main)
  target_compile_definitions(${name} PRIVATE
    SURLENS_DATA_DIR="${SURLENS_DATA_DIR}"
    SURLENS_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    SURLENS_BINARY_DIR="${PROJECT_BINARY_DIR}")
  gtest_discover_tests(${name} DISCOVERY_MODE PRE_TEST PROPERTIES LABELS unit TIMEOUT 600)
endfunction()

file(GLOB SURLENS_UNIT_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/unit/*_test.cpp)
foreach(src ${SURLENS_UNIT_TESTS})
  get_filename_component(name ${src} NAME_WE)
  surlens_add_test(${name} ${src})
endforeach()

# GPU tests: CTest label "gpu", built with the CUDA backend; without a device they skip, loudly.
if(TARGET surlens_cuda)
  file(GLOB SURLENS_GPU_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/gpu/*_test.cpp)
  foreach(src ${SURLENS_GPU_TESTS})
    get_filename_component(name ${src} NAME_WE)
    add_executable(${name} ${src})
    target_link_libraries(${name} PRIVATE SurLens::backends SurLens::warnings GTest::gtest_main)
    target_compile_definitions(${name} PRIVATE SURLENS_DATA_DIR="${SURLENS_DATA_DIR}"
      SURLENS_SOURCE_DIR="${PROJECT_SOURCE_DIR}" SURLENS_BINARY_DIR="${PROJECT_BINARY_DIR}")
    gtest_discover_tests(${name} DISCOVERY_MODE PRE_TEST
      PROPERTIES LABELS gpu TIMEOUT 900 SKIP_REGULAR_EXPRESSION "GPU TEST SKIPPED")
  endforeach()
endif()

add_subdirectory(integration)

if(SURLENS_BUILD_FUZZERS)
  add_subdirectory(fuzz)
endif()
