# Volume-gradient registration: integration tests with the Projection and
# Phantom modules, and the benchmark/protocol program spinereg_bench_vg.
if(NOT TARGET SpineRegVolumeGradient OR NOT TARGET SpineRegProjection OR NOT TARGET SpineRegPhantom
   OR NOT TARGET SpineRegEvaluation)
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
  target_link_libraries(spinereg_bench_vg PRIVATE SpineRegVolumeGradient SpineRegProjection SpineRegPhantom SpineRegEvaluation)
  # Where the metrics' optimum lies at the true pose (case X-rays and our DRR).
  add_executable(spinereg_vg_bias spinereg_vg_bias.cxx)
  target_link_libraries(spinereg_vg_bias PRIVATE SpineRegVolumeGradient SpineRegProjection)
  if(BUILD_TESTING)
    # Keeps the program working on a small case; the numbers come from the full preset (see README of the note).
    add_test(NAME Benchmark.VolumeGradient.SmallCase
      COMMAND spinereg_bench_vg --preset small --out ${CMAKE_CURRENT_BINARY_DIR}/small --trials 2 --methods vgc,vgr)
    set_tests_properties(Benchmark.VolumeGradient.SmallCase PROPERTIES LABELS "benchmark" TIMEOUT 300)
  endif()
endif()

# register-xray under mpirun (every rank builds the pipeline, rank 0
# optimises) must write the same transform as one process.
if(BUILD_TESTING AND TARGET spinereg)
  find_program(SPINEREG_MPIEXEC NAMES mpiexec mpirun)
  if(SPINEREG_HAS_MPI AND SPINEREG_MPIEXEC)
    add_test(NAME SpineRegVolumeGradient.Integration.RegisterXRayMPIEqualsSerial
      COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/register_xray_mpi_check.sh $<TARGET_FILE:spinereg> ${SPINEREG_MPIEXEC}
              ${CMAKE_CURRENT_BINARY_DIR}/mpi_check)
    set_tests_properties(SpineRegVolumeGradient.Integration.RegisterXRayMPIEqualsSerial PROPERTIES
      LABELS "integration;mpi" TIMEOUT 300)
  else()
    add_test(NAME SpineRegVolumeGradient.Integration.RegisterXRayMPIEqualsSerial.skipped
      COMMAND ${CMAKE_COMMAND} -E echo "skipped: MPI or mpirun not found at configure time")
    set_tests_properties(SpineRegVolumeGradient.Integration.RegisterXRayMPIEqualsSerial.skipped PROPERTIES
      LABELS "integration;mpi")
  endif()
endif()
