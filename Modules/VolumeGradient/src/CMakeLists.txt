set(SpineRegVolumeGradient_SRCS
  itkGradientVolumeFilter.cxx
  itkVolumeGradientRenderingFilter.cxx
  itkGradientImageSimilarity.cxx
  itkVolumeGradientImageToImageMetric.cxx
  itkVolumeGradientPopulationEvaluator.cxx
  itkSpineRegXRayPreparation.cxx
  itkSpineRegXRayRegistration.cxx
  itkXRayRegistrationMethod.cxx
  )
if(SPINEREG_STANDALONE)
  spinereg_module_add_library(SpineRegVolumeGradient ${SpineRegVolumeGradient_SRCS})
else()
  itk_module_add_library(SpineRegVolumeGradient ${SpineRegVolumeGradient_SRCS})
endif()
target_link_libraries(SpineRegVolumeGradient PRIVATE nlohmann_json::nlohmann_json)
