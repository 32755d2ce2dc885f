# The build of one tutorial program, included by every Examples/NN_Name/
# CMakeLists.txt: inside the SpineReg tree (the SpineReg targets exist) and
# in a standalone build of one example (it finds ITK and SpineReg; point
# SpineReg_DIR at a SpineReg build or install).
set(SPINEREG_EXAMPLES_DIR ${CMAKE_CURRENT_LIST_DIR})
# find_package(ITK) runs a C test of ITK's HDF5 (FindHDF5), so a standalone
# example needs C besides CXX; enable_language must be called at file scope.
enable_language(C)

# spinereg_example(<NN_Name> MODULE <module> [ARGS <file>...] PASS <regex>)
# Builds Example<NN_Name> from Code.cxx, linked to <module>, SpineRegPhantom
# and SpineRegEvaluation (SpineRegExampleCase.h, beside this file, writes and
# reads the case); with BUILD_TESTING, adds the test SpineRegExamples.<NN_Name>
# (label "example"), which runs it on <file>... (paths in the example's build
# folder) and passes when its output matches <regex>. Inside the tree with
# <module> or the phantom disabled, the example is left out.
function(spinereg_example name)
  cmake_parse_arguments(_e "" "MODULE;PASS" "ARGS" ${ARGN})
  if(NOT TARGET ${_e_MODULE} AND DEFINED SPINEREG_STANDALONE)
    return() # inside the SpineReg tree with the module disabled
  endif()
  if(NOT TARGET ${_e_MODULE})
    find_package(ITK 5.2 REQUIRED)
    include(${ITK_USE_FILE})
    find_package(SpineReg REQUIRED)
  endif()
  if(NOT TARGET SpineRegPhantom OR NOT TARGET SpineRegEvaluation)
    return()
  endif()
  set(exe Example${name})
  add_executable(${exe} Code.cxx)
  target_include_directories(${exe} PRIVATE ${SPINEREG_EXAMPLES_DIR})
  target_link_libraries(${exe} ${_e_MODULE} SpineRegPhantom SpineRegEvaluation)
  if(BUILD_TESTING)
    set(args "")
    foreach(a IN LISTS _e_ARGS)
      list(APPEND args ${CMAKE_CURRENT_BINARY_DIR}/${a})
    endforeach()
    add_test(NAME SpineRegExamples.${name} COMMAND ${exe} ${args})
    set_tests_properties(SpineRegExamples.${name} PROPERTIES LABELS "example"
      PASS_REGULAR_EXPRESSION "${_e_PASS}")
  endif()
endfunction()
