set(DOCUMENTATION "SpineReg ultrasound: ultrasound simulation from CT (reflection,
transmission, occlusion; linear and curvilinear probes), the LC2 similarity metric
(global and patch-wise) and rigid ultrasound-to-CT registration (Gill 2009).")
itk_module(SpineRegUltrasound
  DEPENDS
    SpineRegCore
    SpineRegOptimizers
    ITKCommon
    ITKTransform
    ITKOptimizersv4
    ITKSmoothing
  TEST_DEPENDS
    ITKTestKernel
    ITKGoogleTest
  DESCRIPTION "${DOCUMENTATION}")
