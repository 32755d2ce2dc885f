# Volume-gradient registration: integration tests with the Projection and
# Phantom modules, and the benchmark/protocol program spinereg_bench_vg.
if(NOT TARGET SpineRegVolumeGradient OR NOT TARGET SpineRegProjection OR NOT TARGET SpineRegPhantom)
  return()
endif()
if(BUILD_TESTING)
  add_executable(SpineRegVolumeGradientIntegrationGTest itkVolumeGradientPhantomGTest.cxx)
  target_link_libraries(SpineRegVolumeGradientIntegrationGTest PRIVATE
    SpineRegVolumeGradient SpineRegProjection SpineRegPhantom GTest::gtest GTest::gtest_main)
  gtest_discover_tests(SpineRegVolumeGradientIntegrationGTest TEST_PREFIX "SpineRegVolumeGradient.Integration."
    DISCOVERY_MODE PRE_TEST PROPERTIES LABELS "integration" DISCOVERY_TIMEOUT 60)
endif()
if(SPINEREG_BUILD_BENCHMARKS)
  add_executable(spinereg_bench_vg spinereg_bench_vg.cxx)
  target_link_libraries(spinereg_bench_vg PRIVATE SpineRegVolumeGradient SpineRegProjection SpineRegPhantom)
  if(BUILD_TESTING)
    # Keeps the program working on a small case; the numbers come from the full preset (see README of the note).
    add_test(NAME Benchmark.VolumeGradient.SmallCase
      COMMAND spinereg_bench_vg --preset small --out ${CMAKE_CURRENT_BINARY_DIR}/small --trials 2 --methods vgc,vgr)
    set_tests_properties(Benchmark.VolumeGradient.SmallCase PROPERTIES LABELS "benchmark" TIMEOUT 300)
  endif()
endif()
