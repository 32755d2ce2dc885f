# Umbrella module: depending on SpineReg pulls in every capability module.
get_filename_component(_spinereg_dir "${CMAKE_CURRENT_LIST_FILE}" PATH)
set(DOCUMENTATION "")
if(EXISTS "${_spinereg_dir}/README.md")
  file(READ "${_spinereg_dir}/README.md" DOCUMENTATION)
endif()
itk_module(SpineReg
  DEPENDS
    SpineRegCore
    SpineRegEvaluation
    SpineRegProjection
    SpineRegPhantom
    SpineRegOptimizers
    SpineRegVolumeGradient
    SpineRegUltrasound
    SpineRegGroupwise
    SpineRegRadiativeGaussians
    SpineRegApplications
  EXCLUDE_FROM_DEFAULT
  DESCRIPTION "${DOCUMENTATION}")
