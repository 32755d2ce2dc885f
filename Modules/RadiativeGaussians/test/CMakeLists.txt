set(SpineRegRadiativeGaussiansGTests
  itkRadiativeGaussianKernelsGTest.cxx
  itkRadiativeGaussianSourceGTest.cxx
  itkRadiativeGaussianProjectorGTest.cxx
  itkRadiativeGaussianRegistrationGTest.cxx
  )
if(SPINEREG_STANDALONE)
  spinereg_add_gtest_driver(SpineRegRadiativeGaussians SOURCES ${SpineRegRadiativeGaussiansGTests})
else()
  creategoogletestdriver(SpineRegRadiativeGaussians "${SpineRegRadiativeGaussians-Test_LIBRARIES}"
                         "${SpineRegRadiativeGaussiansGTests}")
endif()
if(SPINEREG_STANDALONE)
  add_executable(spineregRadiativeGaussianBenchmark spineregRadiativeGaussianBenchmark.cxx)
  target_link_libraries(spineregRadiativeGaussianBenchmark PRIVATE SpineRegRadiativeGaussians)
endif()
