set(SpineRegVisualizationGTests
  itkSpineRegVisualizationGTest.cxx
  )
if(SPINEREG_STANDALONE)
  spinereg_add_gtest_driver(SpineRegVisualization SOURCES ${SpineRegVisualizationGTests})
else()
  creategoogletestdriver(SpineRegVisualization "${SpineRegVisualization-Test_LIBRARIES}" "${SpineRegVisualizationGTests}")
endif()
