# surlens-server: the daemon. surlens_server_lib holds everything but main() so that tests and
# tools can link the pieces; the executable is main.cpp alone.
find_package(OpenSSL REQUIRED)
find_package(Boost 1.81 REQUIRED)

file(GLOB SURLENS_SERVER_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
list(REMOVE_ITEM SURLENS_SERVER_SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/main.cpp)

add_library(surlens_server_lib STATIC ${SURLENS_SERVER_SOURCES})
add_library(SurLens::server ALIAS surlens_server_lib)
surlens_include_root(surlens_server_lib server)
# Boost headers as SYSTEM: Beast/Asio/JSON are not warning-clean under -Wconversion -Wshadow.
target_include_directories(surlens_server_lib SYSTEM PUBLIC ${Boost_INCLUDE_DIRS})
target_compile_definitions(surlens_server_lib
  PUBLIC BOOST_ASIO_NO_DEPRECATED BOOST_BEAST_USE_STD_STRING_VIEW
  PRIVATE SURLENS_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
          SURLENS_VERSION="${PROJECT_VERSION}")
target_link_libraries(surlens_server_lib
  PUBLIC SurLens::backends SurLens::proto SurLens::grpc_reflection OpenSSL::SSL OpenSSL::Crypto Threads::Threads
  PRIVATE SurLens::warnings)
# The DICOM storage node (dicom_scp.cpp, dicom_archive.cpp) and PACS query/retrieve
# (pacs_dimse.cpp, pacs_service.cpp): DCMTK's network and data modules.
target_link_libraries(surlens_server_lib PRIVATE DCMTK::dcmnet DCMTK::dcmdata)
# Movies (mp4_writer.cpp): Debian's FFmpeg headers at build time; the libraries are loaded at run
# time (dlopen) by the first movie, so they are not linked.
pkg_check_modules(LIBAV REQUIRED libavcodec libavformat libavutil libswscale)
target_include_directories(surlens_server_lib SYSTEM PRIVATE ${LIBAV_INCLUDE_DIRS})
target_link_libraries(surlens_server_lib PRIVATE ${CMAKE_DL_LIBS})

add_executable(surlens-server main.cpp)
target_link_libraries(surlens-server PRIVATE surlens_server_lib SurLens::warnings)

# surlens-probe: a deployment's smoke test over gRPC (scripts/container-test.sh, docs/DEPLOY.md).
add_executable(surlens-probe probe/main.cpp)
target_link_libraries(surlens-probe PRIVATE SurLens::proto SurLens::grpc SurLens::warnings)
