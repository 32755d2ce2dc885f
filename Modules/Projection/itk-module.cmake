set(DOCUMENTATION "SpineReg projection: HU to linear attenuation conversion and
digitally reconstructed radiographs (DRRs): Siddon (exact radiological path)
and trilinear fixed-step ray casting through a CT for an X-ray view and a
rigid or affine pose, multi-threaded, with empty-space skipping.")
itk_module(SpineRegProjection
  DEPENDS
    SpineRegCore
    ITKCommon
    ITKTransform
    ITKImageFilterBase
  TEST_DEPENDS
    ITKTestKernel
    ITKGoogleTest
  DESCRIPTION "${DOCUMENTATION}")
