set(SpineRegPhantomGTests
  itkSpinePhantomGeneratorGTest.cxx
  itkXRayAcquisitionSimulatorGTest.cxx
  itkSpineRegPhantomCaseGTest.cxx
  )
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/itkUltrasoundAcquisitionSimulatorGTest.cxx)
  list(APPEND SpineRegPhantomGTests itkUltrasoundAcquisitionSimulatorGTest.cxx)
endif()
if(SPINEREG_STANDALONE)
  spinereg_add_gtest_driver(SpineRegPhantom SOURCES ${SpineRegPhantomGTests})
else()
  creategoogletestdriver(SpineRegPhantom "${SpineRegPhantom-Test_LIBRARIES}" "${SpineRegPhantomGTests}")
endif()
