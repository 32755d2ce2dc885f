set(SpineRegCoreGTests
  itkXRayViewGeometryGTest.cxx
  itkSpineRegRigidPoseGTest.cxx
  itkSpineRegIOGTest.cxx
  )
if(SPINEREG_STANDALONE)
  spinereg_add_gtest_driver(SpineRegCore SOURCES ${SpineRegCoreGTests})
else()
  creategoogletestdriver(SpineRegCore "${SpineRegCore-Test_LIBRARIES}" "${SpineRegCoreGTests}")
endif()
