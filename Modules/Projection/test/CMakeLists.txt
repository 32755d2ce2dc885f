set(SpineRegProjectionGTests
  itkDRRImageFilterGTest.cxx
  itkDRRImageFilterGeometryGTest.cxx
  itkDRRImageFilterBitExactGTest.cxx
  itkDRRImageFilterCompactCacheGTest.cxx
  itkDRRRayTraversalGTest.cxx
  itkHUToAttenuationImageFilterGTest.cxx
  )
set(SpineRegProjectionTests
  itkDRRImageFilterTest
  )
if(SPINEREG_STANDALONE)
  spinereg_add_gtest_driver(SpineRegProjection SOURCES ${SpineRegProjectionGTests})
  spinereg_add_classic_test_driver(SpineRegProjection TESTS ${SpineRegProjectionTests})
  spinereg_add_classic_test(MODULE SpineRegProjection NAME itkDRRImageFilterTest
    COMMAND itkDRRImageFilterTest)
else()
  creategoogletestdriver(SpineRegProjection "${SpineRegProjection-Test_LIBRARIES}" "${SpineRegProjectionGTests}")
  createtestdriver(SpineRegProjection "${SpineRegProjection-Test_LIBRARIES}" "${SpineRegProjectionTests}")
  itk_add_test(NAME itkDRRImageFilterTest
    COMMAND SpineRegProjectionTestDriver itkDRRImageFilterTest)
endif()
