set(SpineRegRadiativeGaussians_SRCS
  itkRadiativeGaussianSet.cxx
  itkRadiativeGaussianSource.cxx
  itkRadiativeGaussianProjector.cxx
  itkRadiativeGaussianImageLosses.cxx
  itkRadiativeGaussianPriorFit.cxx
  itkRadiativeGaussianDetectorImages.cxx
  itkRadiativeGaussianPredictor.cxx
  itkRadiativeGaussianRegistration.cxx
  itkGaussianRegistrationMethod.cxx
  )
if(SPINEREG_STANDALONE)
  spinereg_module_add_library(SpineRegRadiativeGaussians ${SpineRegRadiativeGaussians_SRCS})
else()
  itk_module_add_library(SpineRegRadiativeGaussians ${SpineRegRadiativeGaussians_SRCS})
endif()
