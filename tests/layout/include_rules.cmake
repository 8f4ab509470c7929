# The library include rules, read from the one place they are written: the
# "Library map" table of docs/design.md (| Library | Owns | May include | ...).
# Used by check_includes.cmake (the check) and check_includes_selftest.cmake.
#
# A "May include" cell is "-" (nothing but itself), "all", or a comma list of
# other rows' libraries; anything else is an error, so a typo in the doc
# cannot loosen the check.

# Sets <prefix>_LIBS (the row names, in table order) and, per library L,
# <prefix>_ALLOW_<L> (the libraries it may include, itself included) and
# <prefix>_ALL_<L> (TRUE for "all").
function(auxft_read_include_rules doc prefix)
  if(NOT EXISTS "${doc}")
    message(FATAL_ERROR "${doc}: missing (the include rules live in its Library map table)")
  endif()
  # One list entry per line: ';' and '[' ']' (which CMake lists treat
  # specially) are masked first, as the prose around the table may hold them.
  file(READ "${doc}" text)
  string(REPLACE ";" "<semicolon>" text "${text}")
  string(REPLACE "[" "<lbracket>" text "${text}")
  string(REPLACE "]" "<rbracket>" text "${text}")
  string(REPLACE "\n" ";" lines "${text}")
  set(in_table FALSE)
  set(libs "")
  foreach(line IN LISTS lines)
    if(line MATCHES "^\\| *Library *\\| *Owns *\\| *May include *\\|")
      set(in_table TRUE)
      continue()
    endif()
    if(NOT in_table)
      continue()
    endif()
    if(NOT line MATCHES "^\\|")
      break()  # the table ends at its first non-row line
    endif()
    if(line MATCHES "^\\|[-| ]+$")
      continue()  # the |---| separator
    endif()
    if(NOT line MATCHES "^\\| *`([a-z_]+)/` *\\|[^|]*\\|([^|]*)\\|")
      message(FATAL_ERROR "${doc}: Library map row '${line}': expected | `folder/` | owns | may include | ... |")
    endif()
    set(lib "${CMAKE_MATCH_1}")
    string(STRIP "${CMAKE_MATCH_2}" cell)
    list(APPEND libs "${lib}")
    set(${prefix}_ALL_${lib} FALSE PARENT_SCOPE)
    set(allowed "${lib}")
    if(cell STREQUAL "all")
      set(${prefix}_ALL_${lib} TRUE PARENT_SCOPE)
    elseif(NOT cell STREQUAL "-")
      string(REPLACE "," ";" names "${cell}")
      foreach(name IN LISTS names)
        string(STRIP "${name}" name)
        list(APPEND allowed "${name}")
      endforeach()
    endif()
    set(allow_${lib} "${allowed}")
    set(${prefix}_ALLOW_${lib} "${allowed}" PARENT_SCOPE)
  endforeach()
  if(NOT libs)
    message(FATAL_ERROR "${doc}: no Library map table (header | Library | Owns | May include | ...)")
  endif()
  # Every name in a "May include" cell must be a row.
  foreach(lib IN LISTS libs)
    foreach(name IN LISTS allow_${lib})
      if(NOT name IN_LIST libs)
        message(FATAL_ERROR "${doc}: row `${lib}/` may include '${name}', which is no row of the table")
      endif()
    endforeach()
  endforeach()
  set(${prefix}_LIBS "${libs}" PARENT_SCOPE)
endfunction()

# Appends "<what>, but <lib>/ may include only ..." to <out_var> when <target>
# is a row that <lib>'s row does not allow (a folder that is no row is not ours).
function(auxft_note_if_forbidden prefix lib target what out_var)
  if(target IN_LIST ${prefix}_LIBS AND NOT target IN_LIST ${prefix}_ALLOW_${lib})
    list(JOIN ${prefix}_ALLOW_${lib} ", " allowed)
    set(found "${${out_var}}")
    list(APPEND found "${what}, but ${lib}/ may include only ${allowed}")
    set(${out_var} "${found}" PARENT_SCOPE)
  endif()
endfunction()

# Appends to <out_var> one line per include in <lib>'s sources (.h .hpp .cpp
# .cc .def .inc, recursive) of a folder that is a row but not allowed; sets
# <count_var> to the number of files read.
function(auxft_check_lib_includes root prefix lib out_var count_var)
  set(found "${${out_var}}")
  file(GLOB_RECURSE sources LIST_DIRECTORIES FALSE
       "${root}/${lib}/*.h" "${root}/${lib}/*.hpp" "${root}/${lib}/*.cpp" "${root}/${lib}/*.cc"
       "${root}/${lib}/*.def" "${root}/${lib}/*.inc")
  list(LENGTH sources n)
  foreach(src IN LISTS sources)
    file(STRINGS "${src}" includes REGEX "^[ \t]*#[ \t]*include[ \t]*\"[a-z_]+/")
    foreach(inc IN LISTS includes)
      string(REGEX MATCH "\"([a-z_]+)/[^\"]*\"" quoted "${inc}")
      file(RELATIVE_PATH rel "${root}" "${src}")
      auxft_note_if_forbidden(${prefix} ${lib} "${CMAKE_MATCH_1}" "${rel}: #include ${quoted}" found)
    endforeach()
  endforeach()
  set(${out_var} "${found}" PARENT_SCOPE)
  set(${count_var} ${n} PARENT_SCOPE)
endfunction()

# The same for the auxft_<row> targets named in <lib>/CMakeLists.txt
# (comments left out): a link the table does not allow is a violation too.
function(auxft_check_lib_links root prefix lib out_var)
  set(found "${${out_var}}")
  if(NOT EXISTS "${root}/${lib}/CMakeLists.txt")
    return()
  endif()
  file(STRINGS "${root}/${lib}/CMakeLists.txt" lines REGEX "auxft_[a-z_]+")
  foreach(line IN LISTS lines)
    string(REGEX REPLACE "#.*" "" code "${line}")
    string(REGEX MATCHALL "auxft_[a-z_]+" targets "${code}")
    foreach(t IN LISTS targets)
      string(REGEX REPLACE "^auxft_" "" target "${t}")
      auxft_note_if_forbidden(${prefix} ${lib} "${target}" "${lib}/CMakeLists.txt: links ${t}" found)
    endforeach()
  endforeach()
  set(${out_var} "${found}" PARENT_SCOPE)
endfunction()
