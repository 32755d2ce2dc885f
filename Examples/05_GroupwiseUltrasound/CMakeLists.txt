cmake_minimum_required(VERSION 3.16)
project(SpineRegExample05GroupwiseUltrasound CXX)
# Standalone: point SpineReg_DIR at a SpineReg build or install.
if(NOT TARGET SpineRegGroupwise AND DEFINED SPINEREG_STANDALONE)
  return() # inside the SpineReg tree with the module disabled
endif()
if(NOT TARGET SpineRegGroupwise)
  find_package(ITK 5.2 REQUIRED)
  include(${ITK_USE_FILE})
  find_package(SpineReg REQUIRED)
endif()
if(NOT TARGET SpineRegPhantom)
  return()
endif()
add_executable(Example05_GroupwiseUltrasound Code.cxx)
target_link_libraries(Example05_GroupwiseUltrasound SpineRegGroupwise SpineRegPhantom nlohmann_json::nlohmann_json)
if(BUILD_TESTING)
  add_test(NAME SpineRegExamples.05_GroupwiseUltrasound
    COMMAND Example05_GroupwiseUltrasound ${CMAKE_CURRENT_BINARY_DIR}/case ${CMAKE_CURRENT_BINARY_DIR}/groupwise)
  set_tests_properties(SpineRegExamples.05_GroupwiseUltrasound PROPERTIES LABELS "example"
    PASS_REGULAR_EXPRESSION "groupwise: 3 vertebra transforms written")
endif()
