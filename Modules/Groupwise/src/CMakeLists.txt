set(SpineRegGroupwise_SRCS
  itkVertebraRigidParameterization.cxx
  itkVertebraBlockMetricBase.cxx
  itkBiomechanicalConstraintTerm.cxx
  itkVertebraCompositingFilter.cxx
  itkGroupwiseLC2Metric.cxx
  itkBCLC2Metric.cxx
  itkSpineRegGroupwiseRegistration.cxx
  itkSpineRegVertebraPerturbation.cxx
  itkGroupwiseUltrasoundRegistrationMethod.cxx
  )
find_package(nlohmann_json 3.2 REQUIRED)
if(SPINEREG_STANDALONE)
  spinereg_module_add_library(SpineRegGroupwise ${SpineRegGroupwise_SRCS})
else()
  itk_module_add_library(SpineRegGroupwise ${SpineRegGroupwise_SRCS})
endif()
target_link_libraries(SpineRegGroupwise PRIVATE nlohmann_json::nlohmann_json)
