set(SpineRegEvaluation_SRCS
  itkSpineRegEvaluationCase.cxx
  itkSpineRegEvaluationStatistics.cxx
  itkSpineRegRandomStarts.cxx
  )
if(SPINEREG_STANDALONE)
  spinereg_module_add_library(SpineRegEvaluation ${SpineRegEvaluation_SRCS})
else()
  itk_module_add_library(SpineRegEvaluation ${SpineRegEvaluation_SRCS})
endif()
# The case directory's us.json (the beam direction).
target_link_libraries(SpineRegEvaluation PRIVATE nlohmann_json::nlohmann_json)
