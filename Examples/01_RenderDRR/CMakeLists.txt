cmake_minimum_required(VERSION 3.16)
project(SpineRegExample01RenderDRR CXX)
# Standalone: point SpineReg_DIR at a SpineReg build or install.
if(NOT TARGET SpineRegProjection AND DEFINED SPINEREG_STANDALONE)
  return() # inside the SpineReg tree with the module disabled
endif()
if(NOT TARGET SpineRegProjection)
  find_package(ITK 5.2 REQUIRED)
  include(${ITK_USE_FILE})
  find_package(SpineReg REQUIRED)
endif()
add_executable(Example01_RenderDRR Code.cxx)
target_link_libraries(Example01_RenderDRR SpineRegProjection SpineRegPhantom)
if(BUILD_TESTING AND TARGET SpineRegPhantom)
  add_test(NAME SpineRegExamples.01_RenderDRR COMMAND Example01_RenderDRR ${CMAKE_CURRENT_BINARY_DIR}/drr_ap.mha)
  set_tests_properties(SpineRegExamples.01_RenderDRR PROPERTIES LABELS "example"
    PASS_REGULAR_EXPRESSION "Siddon and trilinear agree")
endif()
