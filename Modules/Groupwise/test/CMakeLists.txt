set(SpineRegGroupwiseGTests
  itkVertebraBlocksGTest.cxx
  itkVertebraCompositingGTest.cxx
  itkGroupwiseLC2MetricGTest.cxx
  itkGroupwiseRegistrationGTest.cxx
  )
if(SPINEREG_STANDALONE)
  spinereg_add_gtest_driver(SpineRegGroupwise SOURCES ${SpineRegGroupwiseGTests})
else()
  creategoogletestdriver(SpineRegGroupwise "${SpineRegGroupwise-Test_LIBRARIES}" "${SpineRegGroupwiseGTests}")
endif()
