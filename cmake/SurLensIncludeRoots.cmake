# Each library sees the repository through its own folder only. For a folder such as `renderer`,
# build/include-roots/renderer/ holds one symbolic link, renderer -> the source folder, and is the
# library's PUBLIC include directory: code still writes #include "renderer/volume.h", but a header
# is found only through the libraries a target links, so renderer/ cannot even find server/ or
# cuda/ headers (tests/layout_check.cmake says the same in words). Tests, at the top, see the
# whole tree.
#   surlens_include_root(TARGET FOLDER [INTERFACE])   FOLDER relative to the repository root
function(surlens_include_root target folder)
  string(REPLACE "/" "_" key "${folder}")
  set(root ${PROJECT_BINARY_DIR}/include-roots/${key})
  if(NOT IS_SYMLINK ${root}/${folder})
    get_filename_component(parent ${root}/${folder} DIRECTORY)
    file(MAKE_DIRECTORY ${parent})
    file(CREATE_LINK ${PROJECT_SOURCE_DIR}/${folder} ${root}/${folder} SYMBOLIC)
  endif()
  set(scope PUBLIC)
  if(ARGV2)
    set(scope ${ARGV2})
  endif()
  target_include_directories(${target} ${scope} $<BUILD_INTERFACE:${root}>)
endfunction()
