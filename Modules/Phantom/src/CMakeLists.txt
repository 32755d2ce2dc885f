set(SpineRegPhantom_SRCS
  itkSpinePhantomModel.cxx
  itkSpinePhantomGenerator.cxx
  itkXRayAcquisitionSimulator.cxx
  itkSpineRegPhantomCase.cxx
  )
# The ultrasound acquisition simulator drops in here when it exists.
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/itkUltrasoundAcquisitionSimulator.cxx)
  list(APPEND SpineRegPhantom_SRCS itkUltrasoundAcquisitionSimulator.cxx)
endif()
if(SPINEREG_STANDALONE)
  spinereg_module_add_library(SpineRegPhantom ${SpineRegPhantom_SRCS})
else()
  itk_module_add_library(SpineRegPhantom ${SpineRegPhantom_SRCS})
endif()
target_link_libraries(SpineRegPhantom PRIVATE nlohmann_json::nlohmann_json)
