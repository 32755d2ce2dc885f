cmake_minimum_required(VERSION 3.16)
project(SpineRegExample02RegisterXRayVGC CXX)
include(${CMAKE_CURRENT_SOURCE_DIR}/../SpineRegExample.cmake)
spinereg_example(02_RegisterXRayVGC MODULE SpineRegVolumeGradient
  ARGS case xray_vgc.tfm
  PASS "registered: every vertebra within 2 mm")
