cmake_minimum_required(VERSION 3.16)
project(SpineRegExample03SimulateUltrasound CXX)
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
add_executable(Example03_SimulateUltrasound Code.cxx)
target_link_libraries(Example03_SimulateUltrasound SpineRegUltrasound SpineRegPhantom nlohmann_json::nlohmann_json)
if(BUILD_TESTING)
  add_test(NAME SpineRegExamples.03_SimulateUltrasound
    COMMAND Example03_SimulateUltrasound ${CMAKE_CURRENT_BINARY_DIR}/case ${CMAKE_CURRENT_BINARY_DIR}/simulated_us.nii.gz)
  set_tests_properties(SpineRegExamples.03_SimulateUltrasound PROPERTIES LABELS "example"
    PASS_REGULAR_EXPRESSION "simulated bone interfaces with acoustic shadows behind them")
endif()
