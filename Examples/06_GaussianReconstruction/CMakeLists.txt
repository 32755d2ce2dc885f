cmake_minimum_required(VERSION 3.16)
project(SpineRegExample06GaussianReconstruction CXX)
# Standalone: point SpineReg_DIR at a SpineReg build or install.
if(NOT TARGET SpineRegRadiativeGaussians AND DEFINED SPINEREG_STANDALONE)
  return() # inside the SpineReg tree with the module disabled
endif()
if(NOT TARGET SpineRegRadiativeGaussians)
  find_package(ITK 5.2 REQUIRED)
  include(${ITK_USE_FILE})
  find_package(SpineReg REQUIRED)
endif()
if(NOT TARGET SpineRegPhantom)
  return()
endif()
add_executable(Example06_GaussianReconstruction Code.cxx)
target_link_libraries(Example06_GaussianReconstruction SpineRegRadiativeGaussians SpineRegPhantom)
if(BUILD_TESTING)
  add_test(NAME SpineRegExamples.06_GaussianReconstruction
    COMMAND Example06_GaussianReconstruction ${CMAKE_CURRENT_BINARY_DIR}/case ${CMAKE_CURRENT_BINARY_DIR}/reconstruction.nii.gz)
  set_tests_properties(SpineRegExamples.06_GaussianReconstruction PROPERTIES LABELS "example"
    PASS_REGULAR_EXPRESSION "the registration moved the vertebra closer to the truth")
endif()
