cmake_minimum_required(VERSION 3.16)
project(SpineRegExample04RigidLC2Registration CXX)
include(${CMAKE_CURRENT_SOURCE_DIR}/../SpineRegExample.cmake)
spinereg_example(04_RigidLC2Registration MODULE SpineRegUltrasound
  ARGS case us_rigid.tfm
  PASS "LC2 improved")
