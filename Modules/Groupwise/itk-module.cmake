set(DOCUMENTATION "SpineReg groupwise: per-vertebra rigid registration of a CT to
ultrasound (Gill 2009): n rigid blocks in one parameter vector, compositing of the
per-vertebra CT sub-volumes on the ultrasound grid, the biomechanical constraint
(intervertebral springs) and BCLC2 = LC2 - sigma E, optimised with CMA-ES.")
itk_module(SpineRegGroupwise
  DEPENDS
    SpineRegCore
    SpineRegUltrasound
    SpineRegOptimizers
    ITKCommon
    ITKTransform
    ITKIOTransformBase
    ITKOptimizersv4
  TEST_DEPENDS
    ITKTestKernel
    ITKGoogleTest
  DESCRIPTION "${DOCUMENTATION}")
