cmake_minimum_required(VERSION 3.16)
project(SpineRegExample05GroupwiseUltrasound CXX)
include(${CMAKE_CURRENT_SOURCE_DIR}/../SpineRegExample.cmake)
spinereg_example(05_GroupwiseUltrasound MODULE SpineRegGroupwise
  ARGS case groupwise
  PASS "groupwise: 3 vertebra transforms written")
