cmake_minimum_required(VERSION 3.16)
project(SpineRegExample03SimulateUltrasound CXX)
include(${CMAKE_CURRENT_SOURCE_DIR}/../SpineRegExample.cmake)
spinereg_example(03_SimulateUltrasound MODULE SpineRegUltrasound
  ARGS case simulated_us.nii.gz
  PASS "simulated bone interfaces with acoustic shadows behind them")
