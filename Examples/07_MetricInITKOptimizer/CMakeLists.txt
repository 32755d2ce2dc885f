cmake_minimum_required(VERSION 3.16)
project(SpineRegExample07MetricInITKOptimizer CXX)
include(${CMAKE_CURRENT_SOURCE_DIR}/../SpineRegExample.cmake)
spinereg_example(07_MetricInITKOptimizer MODULE SpineRegVolumeGradient
  ARGS case
  PASS "Powell improved the metric and the TRE")
