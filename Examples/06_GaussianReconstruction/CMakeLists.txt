cmake_minimum_required(VERSION 3.16)
project(SpineRegExample06GaussianReconstruction CXX)
include(${CMAKE_CURRENT_SOURCE_DIR}/../SpineRegExample.cmake)
spinereg_example(06_GaussianReconstruction MODULE SpineRegRadiativeGaussians
  ARGS case reconstruction.nii.gz
  PASS "the registration moved the vertebra closer to the truth")
