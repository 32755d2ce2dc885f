set(SpineRegOptimizersGTests
  itkCMAEvolutionStrategyCoreGTest.cxx
  itkPopulationEvaluatorGTest.cxx
  itkCMAEvolutionStrategyOptimizerv4GTest.cxx
  itkParameterSubsetMetricGTest.cxx
  )
if(SPINEREG_STANDALONE)
  spinereg_add_gtest_driver(SpineRegOptimizers SOURCES ${SpineRegOptimizersGTests})
else()
  creategoogletestdriver(SpineRegOptimizers "${SpineRegOptimizers-Test_LIBRARIES}" "${SpineRegOptimizersGTests}")
endif()

# MPI: a plain program run by mpirun inside CTest. Without MPI, or without
# mpirun, the test is registered and reports itself skipped.
if(SPINEREG_STANDALONE)
  if(SPINEREG_HAS_MPI AND MPIEXEC_EXECUTABLE)
    add_executable(itkMPIPopulationEvaluatorTest itkMPIPopulationEvaluatorTest.cxx)
    target_link_libraries(itkMPIPopulationEvaluatorTest PRIVATE SpineRegOptimizers)
    foreach(_case "equal;2" "equal;3" "setupfail;2" "masterfail;2")
      list(GET _case 0 _mode)
      list(GET _case 1 _np)
      set(_name SpineRegOptimizers.MPIPopulationEvaluator.${_mode}_np${_np})
      add_test(NAME ${_name}
        COMMAND ${MPIEXEC_EXECUTABLE} --allow-run-as-root --oversubscribe ${MPIEXEC_NUMPROC_FLAG} ${_np}
                $<TARGET_FILE:itkMPIPopulationEvaluatorTest> ${_mode})
      set(_env "OMPI_ALLOW_RUN_AS_ROOT=1;OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1;OMPI_MCA_btl_vader_single_copy_mechanism=none;OMPI_MCA_rmaps_base_oversubscribe=1")
      if(SPINEREG_USE_SANITIZERS)
        # OpenMPI's plugins (dlclosed at MPI_Finalize, so not suppressible by
        # name) keep allocations until exit: no leak check for these
        # processes; ASan and UBSan checks stay on.
        list(APPEND _env "LSAN_OPTIONS=detect_leaks=0")
      endif()
      set_tests_properties(${_name} PROPERTIES LABELS "unit;mpi" TIMEOUT 60 ENVIRONMENT "${_env}")
    endforeach()
  else()
    if(NOT SPINEREG_HAS_MPI)
      set(_why "MPI (libopenmpi-dev) was not found at configure time")
    else()
      set(_why "mpirun (openmpi-bin) was not found at configure time")
    endif()
    add_test(NAME SpineRegOptimizers.MPIPopulationEvaluator.skipped
      COMMAND sh -c "echo 'SKIPPED: ${_why}; install libopenmpi-dev openmpi-bin and reconfigure'; exit 77")
    set_tests_properties(SpineRegOptimizers.MPIPopulationEvaluator.skipped PROPERTIES
      LABELS "unit;mpi" SKIP_RETURN_CODE 77)
  endif()
endif()
