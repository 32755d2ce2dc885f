# Ultrasound (LC2) on the phantom: the 1-D landscape scan through the truth
# (diagnosis), and the elastix comparison script (manual, see its header).
if(NOT TARGET SpineRegUltrasound OR NOT TARGET SpineRegEvaluation)
  return()
endif()
if(SPINEREG_BUILD_BENCHMARKS)
  add_executable(spinereg_us_scan spinereg_us_scan.cxx)
  target_link_libraries(spinereg_us_scan PRIVATE SpineRegUltrasound SpineRegEvaluation)
endif()
if(SPINEREG_BUILD_BENCHMARKS)
  # The random-start protocol (the Evaluation module's) with LC2 and (optionally) elastix from the same starts.
  add_executable(spinereg_us_protocol spinereg_us_protocol.cxx)
  target_link_libraries(spinereg_us_protocol PRIVATE SpineRegUltrasound SpineRegEvaluation ${ITK_LIBRARIES})
endif()
