# Ultrasound (LC2) on the phantom: the 1-D landscape scan through the truth
# (diagnosis), and the elastix comparison script (manual, see its header).
if(NOT TARGET SpineRegUltrasound)
  return()
endif()
if(SPINEREG_BUILD_BENCHMARKS)
  add_executable(spinereg_us_scan spinereg_us_scan.cxx)
  target_link_libraries(spinereg_us_scan PRIVATE SpineRegUltrasound nlohmann_json::nlohmann_json)
endif()
if(SPINEREG_BUILD_BENCHMARKS)
  # The random-start protocol with LC2 and (optionally) elastix from the same starts.
  add_executable(spinereg_us_protocol spinereg_us_protocol.cxx)
  target_link_libraries(spinereg_us_protocol PRIVATE SpineRegUltrasound nlohmann_json::nlohmann_json ${ITK_LIBRARIES})
endif()
