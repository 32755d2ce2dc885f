cmake_minimum_required(VERSION 3.16)
project(SpineRegExample08RegistrationPipeline CXX)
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
add_executable(Example08_RegistrationPipeline Code.cxx)
target_link_libraries(Example08_RegistrationPipeline SpineRegVolumeGradient SpineRegPhantom)
if(BUILD_TESTING)
  add_test(NAME SpineRegExamples.08_RegistrationPipeline
    COMMAND Example08_RegistrationPipeline ${CMAKE_CURRENT_BINARY_DIR}/case ${CMAKE_CURRENT_BINARY_DIR}/ct_in_world.nii.gz)
  set_tests_properties(SpineRegExamples.08_RegistrationPipeline PROPERTIES LABELS "example"
    PASS_REGULAR_EXPRESSION "registered: every vertebra within 2 mm")
endif()
