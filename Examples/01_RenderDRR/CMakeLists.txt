cmake_minimum_required(VERSION 3.16)
project(SpineRegExample01RenderDRR CXX)
include(${CMAKE_CURRENT_SOURCE_DIR}/../SpineRegExample.cmake)
spinereg_example(01_RenderDRR MODULE SpineRegProjection
  ARGS drr_ap.mha
  PASS "Siddon and trilinear agree")
