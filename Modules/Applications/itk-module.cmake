set(DOCUMENTATION "The spinereg command line: phantom generation, DRRs, registration
commands and the demo, on top of the SpineReg library modules.")
itk_module(SpineRegApplications
  DEPENDS
    SpineRegCore
    SpineRegEvaluation
    SpineRegProjection
    SpineRegPhantom
    SpineRegVolumeGradient
    SpineRegUltrasound
    SpineRegGroupwise
    SpineRegRadiativeGaussians
  TEST_DEPENDS
    ITKGoogleTest
  EXCLUDE_FROM_DEFAULT
  DESCRIPTION "${DOCUMENTATION}")
