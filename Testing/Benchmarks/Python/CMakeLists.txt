# Python-versus-C++ cost of one DRR (bench_drr.py): the same RenderDRR call
# timed in spinereg_bench_render_drr and through spinereg.render_drr. Not a
# timed test: the CTest entry runs the script once on the small phantom to
# keep it working.
if(NOT TARGET SpineRegProjection)
  return()
endif()
add_executable(spinereg_bench_render_drr spinereg_bench_render_drr.cxx)
target_link_libraries(spinereg_bench_render_drr PRIVATE SpineRegProjection)
if(BUILD_TESTING AND TARGET _spinereg)
  add_test(NAME Benchmark.Python.DRRSmallCase
    COMMAND ${CMAKE_COMMAND} -E env PYTHONPATH=${PROJECT_BINARY_DIR}/python
      ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/bench_drr.py --size small --repeat 2
      --bench $<TARGET_FILE:spinereg_bench_render_drr> --work ${CMAKE_CURRENT_BINARY_DIR}/small)
  set_tests_properties(Benchmark.Python.DRRSmallCase PROPERTIES LABELS "benchmark;python" TIMEOUT 300)
endif()
