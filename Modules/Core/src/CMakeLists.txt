set(SpineRegCore_SRCS
  itkXRayViewGeometry.cxx
  itkSpineRegRigidPose.cxx
  itkSpineRegLabelUtilities.cxx
  itkSpineRegResampleCT.cxx
  itkSpineRegIO.cxx
  itkSpineRegCaseTruth.cxx
  itkSpineRegThreading.cxx
  itkSpineRegistrationMethodBase.cxx
  )
if(SPINEREG_STANDALONE)
  spinereg_module_add_library(SpineRegCore ${SpineRegCore_SRCS})
else()
  itk_module_add_library(SpineRegCore ${SpineRegCore_SRCS})
endif()
target_link_libraries(SpineRegCore PRIVATE nlohmann_json::nlohmann_json)
