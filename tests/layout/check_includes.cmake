# The include-rule check (ctest layout.include_rules):
#   cmake -DSOURCE_DIR=<tree> -P tests/layout/check_includes.cmake
# Reads the allowed table from <tree>/docs/design.md (Library map) and fails,
# listing every violation, when a library's sources include a folder its row
# does not allow (e.g. data/ including nn/), when its CMakeLists.txt links
# such a library, or when a row names a folder that is not there.
cmake_minimum_required(VERSION 3.20)

if(NOT SOURCE_DIR)
  message(FATAL_ERROR "usage: cmake -DSOURCE_DIR=<source tree> -P check_includes.cmake")
endif()
include("${CMAKE_CURRENT_LIST_DIR}/include_rules.cmake")

auxft_read_include_rules("${SOURCE_DIR}/docs/design.md" rules)

set(violations "")
set(files 0)
foreach(lib IN LISTS rules_LIBS)
  if(NOT IS_DIRECTORY "${SOURCE_DIR}/${lib}")
    list(APPEND violations "docs/design.md: the Library map names ${lib}/, which is not a folder of the tree")
    continue()
  endif()
  if(rules_ALL_${lib})
    continue()  # "all": nothing to check
  endif()
  auxft_check_lib_includes("${SOURCE_DIR}" rules ${lib} violations n)
  auxft_check_lib_links("${SOURCE_DIR}" rules ${lib} violations)
  math(EXPR files "${files} + ${n}")
endforeach()

if(violations)
  list(LENGTH violations count)
  list(JOIN violations "\n  " text)
  message(FATAL_ERROR "${count} include-rule violation(s) (rules: docs/design.md, Library map):\n  ${text}")
endif()
list(LENGTH rules_LIBS n_libs)
message(STATUS "include rules hold: ${files} files in ${n_libs} libraries")
