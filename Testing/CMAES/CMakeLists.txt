# CMA-ES: evaluations-to-target against the independent python3-cmaes.
if(TARGET SpineRegOptimizers)
  add_executable(spineregCMAESEvaluationsToTarget spineregCMAESEvaluationsToTarget.cxx)
  target_link_libraries(spineregCMAESEvaluationsToTarget PRIVATE SpineRegOptimizers)
  target_include_directories(spineregCMAESEvaluationsToTarget PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
endif()
