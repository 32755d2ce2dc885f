set(SpineRegOptimizersGTests
  itkCMAEvolutionStrategyCoreGTest.cxx
  )
if(SPINEREG_STANDALONE)
  spinereg_add_gtest_driver(SpineRegOptimizers SOURCES ${SpineRegOptimizersGTests})
  target_include_directories(SpineRegOptimizersGTestDriver PRIVATE ${SPINEREG_SOURCE_DIR}/Testing/CMAES)
else()
  creategoogletestdriver(SpineRegOptimizers "${SpineRegOptimizers-Test_LIBRARIES}" "${SpineRegOptimizersGTests}")
endif()
