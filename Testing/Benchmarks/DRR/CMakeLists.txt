# DRR benchmark: ours (Siddon, trilinear) against plastimatch drr -i exact and
# ITK's RayCastInterpolateImageFunction. Not a timed test: the CTest entry
# runs the script on a small case only to keep the script path working.
if(NOT TARGET SpineRegProjection)
  return()
endif()
add_executable(spinereg_bench_drr spinereg_bench_drr.cxx)
target_link_libraries(spinereg_bench_drr PRIVATE SpineRegProjection)
if(BUILD_TESTING)
  add_test(NAME Benchmark.DRR.SmallCase
    COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/run_drr_benchmark.sh --small --repeat 1
      --bench $<TARGET_FILE:spinereg_bench_drr> --work ${CMAKE_CURRENT_BINARY_DIR}/small)
  set_tests_properties(Benchmark.DRR.SmallCase PROPERTIES LABELS "benchmark" TIMEOUT 120)
endif()
