cmake_minimum_required(VERSION 3.16)
project(SpineRegExample04RigidLC2Registration CXX)
# Standalone: point SpineReg_DIR at a SpineReg build or install.
if(NOT TARGET SpineRegUltrasound AND DEFINED SPINEREG_STANDALONE)
  return() # inside the SpineReg tree with the module disabled
endif()
if(NOT TARGET SpineRegUltrasound)
  find_package(ITK 5.2 REQUIRED)
  include(${ITK_USE_FILE})
  find_package(SpineReg REQUIRED)
endif()
if(NOT TARGET SpineRegPhantom)
  return()
endif()
add_executable(Example04_RigidLC2Registration Code.cxx)
target_link_libraries(Example04_RigidLC2Registration SpineRegUltrasound SpineRegPhantom nlohmann_json::nlohmann_json)
if(BUILD_TESTING)
  add_test(NAME SpineRegExamples.04_RigidLC2Registration
    COMMAND Example04_RigidLC2Registration ${CMAKE_CURRENT_BINARY_DIR}/case ${CMAKE_CURRENT_BINARY_DIR}/us_rigid.tfm)
  set_tests_properties(SpineRegExamples.04_RigidLC2Registration PROPERTIES LABELS "example"
    PASS_REGULAR_EXPRESSION "LC2 improved")
endif()
