set(SpineRegUltrasoundGTests
  itkUltrasoundSimulationGTest.cxx
  itkLC2GTest.cxx
  itkUltrasoundRigidRegistrationGTest.cxx
  )
if(SPINEREG_STANDALONE)
  spinereg_add_gtest_driver(SpineRegUltrasound SOURCES ${SpineRegUltrasoundGTests})
else()
  creategoogletestdriver(SpineRegUltrasound "${SpineRegUltrasound-Test_LIBRARIES}" "${SpineRegUltrasoundGTests}")
endif()
# Benchmark (not a unit test): time per simulation + LC2 evaluation.
add_executable(SpineRegUltrasoundBenchmark itkLC2MetricBenchmark.cxx)
target_link_libraries(SpineRegUltrasoundBenchmark PRIVATE SpineRegUltrasound)
