set(SpineRegEvaluationGTests
  itkSpineRegEvaluationStatisticsGTest.cxx
  itkSpineRegRandomStartsGTest.cxx
  itkSpineRegEvaluationCaseGTest.cxx
  )
if(SPINEREG_STANDALONE)
  spinereg_add_gtest_driver(SpineRegEvaluation SOURCES ${SpineRegEvaluationGTests})
else()
  creategoogletestdriver(SpineRegEvaluation "${SpineRegEvaluation-Test_LIBRARIES}" "${SpineRegEvaluationGTests}")
endif()
