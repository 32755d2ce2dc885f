cmake_minimum_required(VERSION 3.16)
project(SpineRegExample07MetricInITKOptimizer CXX)
# Standalone: point SpineReg_DIR at a SpineReg build or install.
if(NOT TARGET SpineRegVolumeGradient AND DEFINED SPINEREG_STANDALONE)
  return() # inside the SpineReg tree with the module disabled
endif()
if(NOT TARGET SpineRegVolumeGradient)
  find_package(ITK 5.2 REQUIRED)
  include(${ITK_USE_FILE})
  find_package(SpineReg REQUIRED)
endif()
if(NOT TARGET SpineRegPhantom)
  return()
endif()
add_executable(Example07_MetricInITKOptimizer Code.cxx)
target_link_libraries(Example07_MetricInITKOptimizer SpineRegVolumeGradient SpineRegPhantom)
if(BUILD_TESTING)
  add_test(NAME SpineRegExamples.07_MetricInITKOptimizer
    COMMAND Example07_MetricInITKOptimizer ${CMAKE_CURRENT_BINARY_DIR}/case)
  set_tests_properties(SpineRegExamples.07_MetricInITKOptimizer PROPERTIES LABELS "example"
    PASS_REGULAR_EXPRESSION "Powell improved the metric and the TRE")
endif()
