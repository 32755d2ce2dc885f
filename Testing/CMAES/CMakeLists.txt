# CMA-ES: evaluations-to-target against the independent python3-cmaes, and
# the population-parallel benchmark.
if(TARGET SpineRegOptimizers)
  add_executable(spineregCMAESEvaluationsToTarget spineregCMAESEvaluationsToTarget.cxx)
  target_link_libraries(spineregCMAESEvaluationsToTarget PRIVATE SpineRegOptimizers)
  # The problem definitions are shared with the module's unit tests.
  target_include_directories(spineregCMAESEvaluationsToTarget PRIVATE ${SPINEREG_SOURCE_DIR}/Modules/Optimizers/test)

  # Quick comparison (n = 6, 3 seeds, ~2 s); the full table: run
  # /usr/bin/python3 compare_cmaes.py <bin>/spineregCMAESEvaluationsToTarget
  # Skipped (exit 77) when python3-cmaes or python3-numpy is missing.
  if(BUILD_TESTING AND EXISTS /usr/bin/python3)
    add_test(NAME SpineRegOptimizers.CMAESComparison.quick
      COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/compare_cmaes.py
              $<TARGET_FILE:spineregCMAESEvaluationsToTarget> --quick)
    set_tests_properties(SpineRegOptimizers.CMAESComparison.quick PROPERTIES
      LABELS "comparison" SKIP_RETURN_CODE 77 TIMEOUT 120)
  endif()

  if(SPINEREG_BUILD_BENCHMARKS)
    add_executable(spineregPopulationParallelBenchmark spineregPopulationParallelBenchmark.cxx)
    target_link_libraries(spineregPopulationParallelBenchmark PRIVATE SpineRegOptimizers)
  endif()
endif()
