# The include-rule check must fail where it should (ctest
# layout.include_rules_catch_violations):
#   cmake -DSOURCE_DIR=<tree> -DWORK_DIR=<scratch> -P check_includes_selftest.cmake
# Builds small trees under WORK_DIR with the real docs/design.md, one folder
# per row, and runs check_includes.cmake on each: a clean tree passes; a data/
# header including nn/, a data/ CMakeLists linking auxft_nn, a row without its
# folder and a misspelt "May include" entry each fail with their message.
cmake_minimum_required(VERSION 3.20)

if(NOT SOURCE_DIR OR NOT WORK_DIR)
  message(FATAL_ERROR "usage: cmake -DSOURCE_DIR=<tree> -DWORK_DIR=<scratch> -P check_includes_selftest.cmake")
endif()
include("${CMAKE_CURRENT_LIST_DIR}/include_rules.cmake")
auxft_read_include_rules("${SOURCE_DIR}/docs/design.md" rules)

# A tree every rule holds in: each row's folder, includes of allowed folders,
# an "all" row including anything, a comment naming a forbidden target.
function(make_clean_tree dir)
  file(REMOVE_RECURSE "${dir}")
  file(MAKE_DIRECTORY "${dir}/docs")
  file(COPY "${SOURCE_DIR}/docs/design.md" DESTINATION "${dir}/docs")
  foreach(lib IN LISTS rules_LIBS)
    file(MAKE_DIRECTORY "${dir}/${lib}")
  endforeach()
  file(WRITE "${dir}/data/ok.cpp" "#include \"data/ok.h\"\n#include \"core/tensor.h\"\n#include <vector>\n#include \"support/local.h\"\n")
  file(WRITE "${dir}/data/CMakeLists.txt" "# not auxft_nn (docs/design.md)\ntarget_link_libraries(auxft_data PUBLIC auxft_core auxft_util)\n")
  file(WRITE "${dir}/tests/any_test.cpp" "#include \"nn/module.h\"\n#include \"apps/command.h\"\n")
endfunction()

# Runs the check on dir; `expect` is "" for a pass, else a text the failure must contain.
function(expect_check dir expect)
  execute_process(COMMAND "${CMAKE_COMMAND}" "-DSOURCE_DIR=${dir}" -P "${CMAKE_CURRENT_LIST_DIR}/check_includes.cmake"
                  RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
  string(REGEX REPLACE "[ \t\r\n]+" " " said "${out}${err}")  # CMake wraps long messages
  if(expect STREQUAL "")
    if(NOT rc EQUAL 0)
      message(FATAL_ERROR "the check failed on a clean tree (${dir}):\n${said}")
    endif()
  else()
    if(rc EQUAL 0)
      message(FATAL_ERROR "the check passed, expected a failure with '${expect}' (${dir})")
    endif()
    string(FIND "${said}" "${expect}" at)
    if(at EQUAL -1)
      message(FATAL_ERROR "the check failed without '${expect}' (${dir}):\n${said}")
    endif()
  endif()
endfunction()

set(tree "${WORK_DIR}/tree")
make_clean_tree("${tree}")
expect_check("${tree}" "")

file(WRITE "${tree}/data/bad.h" "#pragma once\n  #  include \"nn/module.h\"\n")
expect_check("${tree}" "data/bad.h: #include \"nn/module.h\", but data/ may include only data, util, core")

make_clean_tree("${tree}")
file(APPEND "${tree}/data/CMakeLists.txt" "target_link_libraries(auxft_data PUBLIC auxft_nn)\n")
expect_check("${tree}" "data/CMakeLists.txt: links auxft_nn, but data/ may include only")

make_clean_tree("${tree}")
file(REMOVE_RECURSE "${tree}/bench")
expect_check("${tree}" "the Library map names bench/, which is not a folder")

make_clean_tree("${tree}")
file(READ "${tree}/docs/design.md" doc)
string(REGEX REPLACE "(\\| `datasets/` \\|[^|]*\\| )util, " "\\1utill, " doc "${doc}")
file(WRITE "${tree}/docs/design.md" "${doc}")
expect_check("${tree}" "row `datasets/` may include 'utill', which is no row of the table")

file(REMOVE_RECURSE "${WORK_DIR}")
message(STATUS "the include-rule check catches each kind of violation")
