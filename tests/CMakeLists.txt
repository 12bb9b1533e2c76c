# Unit tests: every tests/unit/NAME_test.cpp is one GoogleTest binary; its cases become CTest tests.
# Tests read real data from ${SURLENS_DATA_DIR} (scripts/setup.sh fetches it): missing data fails.
find_package(GTest REQUIRED)
include(GoogleTest)
set(SURLENS_DATA_DIR ${PROJECT_SOURCE_DIR}/data CACHE PATH "Folder with the demo and test data")

function(surlens_add_test name)
  add_executable(${name} ${ARGN})
  target_link_libraries(${name} PRIVATE SurLens::backends SurLens::test_support SurLens::warnings
                                        GTest::gtest_main)
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR})  # tests see the whole tree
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

# Daemon pieces in process (no daemon started): every tests/server/NAME_test.cpp links the server
# library. CTest label "unit".
if(TARGET surlens_server_lib)
  file(GLOB SURLENS_SERVER_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/server/*_test.cpp)
  foreach(src ${SURLENS_SERVER_TESTS})
    get_filename_component(name ${src} NAME_WE)
    surlens_add_test(server_${name} ${src})
    target_link_libraries(server_${name} PRIVATE SurLens::server)
  endforeach()
endif()

# The layering rule, checked on every test run (it fails when a renderer/ file includes upwards).
add_test(NAME Layout.RendererIncludesNothingAbove
  COMMAND ${CMAKE_COMMAND} -DROOT=${PROJECT_SOURCE_DIR} -P ${CMAKE_CURRENT_SOURCE_DIR}/layout_check.cmake)

# The container recipe, checked without building it (scripts/container-test.sh builds and runs
# it): COPY sources present and not ignored, packages known to apt, and every library the built
# daemon loads installed in the runtime stage.
if(TARGET surlens-server)
  add_test(NAME Docker.ImageRecipeIsComplete
    COMMAND ${PROJECT_SOURCE_DIR}/scripts/check-dockerfile.py --daemon $<TARGET_FILE:surlens-server>)
endif()
add_test(NAME Docker.OrthancRecipeIsComplete
  COMMAND ${PROJECT_SOURCE_DIR}/scripts/check-dockerfile.py
          --dockerfile ${PROJECT_SOURCE_DIR}/docker/orthanc/Dockerfile
          --context ${PROJECT_SOURCE_DIR}/docker/orthanc)

# GPU tests: CTest label "gpu", built with the CUDA backend; without a device they skip, loudly.
if(TARGET surlens_cuda)
  file(GLOB SURLENS_GPU_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/gpu/*_test.cpp)
  foreach(src ${SURLENS_GPU_TESTS})
    get_filename_component(name ${src} NAME_WE)
    add_executable(${name} ${src})
    target_link_libraries(${name} PRIVATE SurLens::backends SurLens::warnings GTest::gtest_main)
    target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR})
    target_compile_definitions(${name} PRIVATE SURLENS_DATA_DIR="${SURLENS_DATA_DIR}"
      SURLENS_SOURCE_DIR="${PROJECT_SOURCE_DIR}" SURLENS_BINARY_DIR="${PROJECT_BINARY_DIR}")
    gtest_discover_tests(${name} DISCOVERY_MODE PRE_TEST
      PROPERTIES LABELS gpu TIMEOUT 900 SKIP_REGULAR_EXPRESSION "GPU TEST SKIPPED")
  endforeach()
endif()

if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/integration/CMakeLists.txt AND TARGET surlens-server)
  add_subdirectory(integration)
endif()

if(SURLENS_BUILD_FUZZERS)
  add_subdirectory(fuzz)
endif()

# Browser end-to-end tests (tests/e2e/, node's test runner driving Debian's Chromium through
# playwright-core) against the real daemon. `npm ci` at the repo root installs playwright-core.
find_program(SURLENS_NODE node)
if(TARGET surlens-server AND SURLENS_NODE AND EXISTS ${PROJECT_SOURCE_DIR}/tests/e2e)
  add_test(NAME web_e2e COMMAND ${SURLENS_NODE} --test ${PROJECT_SOURCE_DIR}/tests/e2e/
           WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
  set_tests_properties(web_e2e PROPERTIES LABELS e2e TIMEOUT 900 RUN_SERIAL TRUE
    ENVIRONMENT "SURLENS_SERVER_BIN=$<TARGET_FILE:surlens-server>;SURLENS_DATA_DIR=${SURLENS_DATA_DIR}")
endif()

# ESLint over every JavaScript file (eslint.config.mjs; `npm ci` installs it): warnings fail too.
if(SURLENS_NODE AND EXISTS ${PROJECT_SOURCE_DIR}/eslint.config.mjs)
  add_test(NAME Lint.JavaScript
           COMMAND ${SURLENS_NODE} node_modules/eslint/bin/eslint.js --max-warnings 0 .
           WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
  set_tests_properties(Lint.JavaScript PROPERTIES LABELS lint TIMEOUT 300)
endif()

# clang-tidy (.clang-tidy) over the renderer's sources, through scripts/tidy.sh and the build's
# compile_commands.json: any check that fires fails.
find_program(SURLENS_CLANG_TIDY clang-tidy)
if(SURLENS_CLANG_TIDY)
  add_test(NAME Lint.ClangTidy COMMAND bash scripts/tidy.sh WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
  set_tests_properties(Lint.ClangTidy PROPERTIES LABELS lint TIMEOUT 900)
endif()

# The Kubernetes manifests (deploy/kubernetes), validated offline against the API schemas and
# against each other and the daemon's flags and metrics (npm kubernetes-models and yaml).
if(SURLENS_NODE AND EXISTS ${PROJECT_SOURCE_DIR}/deploy/kubernetes)
  add_test(NAME Kubernetes.ManifestsValidate COMMAND ${SURLENS_NODE} tests/k8s/validate.mjs
           WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
endif()
# The lab stack (docker/compose.yaml: SurLens and Orthanc), checked without running it
# (scripts/lab-stack-test.sh runs it): the services find each other, loopback-only ports, the
# daemon's variables, the viewer's origin allowed.
if(SURLENS_NODE)
  add_test(NAME Docker.LabStackIsConsistent COMMAND ${SURLENS_NODE} tests/docker/validate_compose.mjs
           WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
endif()
