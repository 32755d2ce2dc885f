set(SpineRegVolumeGradientGTests
  itkGradientVolumeFilterGTest.cxx
  itkVolumeGradientRenderingGTest.cxx
  itkGradientVolumePipelineGTest.cxx
  itkVolumeGradientMetricGTest.cxx
  itkBestNeighborOptimizerv4GTest.cxx
  itkVolumeGradientRegistrationGTest.cxx
  )
if(SPINEREG_STANDALONE)
  spinereg_add_gtest_driver(SpineRegVolumeGradient SOURCES ${SpineRegVolumeGradientGTests})
else()
  creategoogletestdriver(SpineRegVolumeGradient "${SpineRegVolumeGradient-Test_LIBRARIES}" "${SpineRegVolumeGradientGTests}")
endif()
