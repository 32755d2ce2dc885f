set(DOCUMENTATION "SpineReg phantom: a parametric lumbar spine (CT in HU, VerSe label map,
curvature, per-vertebra poses) rendered analytically on any grid, and acquisition
simulators that are deliberately different from the registration models
(polychromatic X-rays with scatter, Poisson noise and detector blur), plus the
writer of a complete synthetic case directory.")
itk_module(SpineRegPhantom
  DEPENDS
    SpineRegCore
    ITKCommon
    ITKIOImageBase
  PRIVATE_DEPENDS
    ITKIONIFTI
    ITKIOMeta
  TEST_DEPENDS
    ITKTestKernel
    ITKGoogleTest
  DESCRIPTION "${DOCUMENTATION}")
