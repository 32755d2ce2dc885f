set(SpineRegRadiativeGaussiansGTests
  itkRadiativeGaussianKernelsGTest.cxx
  itkRadiativeGaussianSourceGTest.cxx
  itkRadiativeGaussianProjectorGTest.cxx
  )
if(SPINEREG_STANDALONE)
  spinereg_add_gtest_driver(SpineRegRadiativeGaussians SOURCES ${SpineRegRadiativeGaussiansGTests})
else()
  creategoogletestdriver(SpineRegRadiativeGaussians "${SpineRegRadiativeGaussians-Test_LIBRARIES}"
                         "${SpineRegRadiativeGaussiansGTests}")
endif()
