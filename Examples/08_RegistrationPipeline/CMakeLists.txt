cmake_minimum_required(VERSION 3.16)
project(SpineRegExample08RegistrationPipeline CXX)
include(${CMAKE_CURRENT_SOURCE_DIR}/../SpineRegExample.cmake)
spinereg_example(08_RegistrationPipeline MODULE SpineRegVolumeGradient
  ARGS case ct_in_world.nii.gz
  PASS "registered: every vertebra within 2 mm")
