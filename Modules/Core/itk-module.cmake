set(DOCUMENTATION "SpineReg core: X-ray view geometry (source, detector, 3x4 projection
matrix, JSON), rigid-pose helpers, vertebra label utilities, target registration
error and safe (atomic) output writing.")
itk_module(SpineRegCore
  DEPENDS
    ITKCommon
    ITKTransform
    ITKIOImageBase
    ITKIOGDCM
    ITKZLIB
    ITKIOTransformBase
  TEST_DEPENDS
    ITKTestKernel
    ITKGoogleTest
  DESCRIPTION "${DOCUMENTATION}")
