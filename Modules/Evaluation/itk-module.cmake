set(DOCUMENTATION "SpineReg evaluation protocol: the seeded random starts (uniform
+-mm / +-deg about the registered region's centre), a phantom case as the
protocols read it, the target registration errors they score (bbox-TRE over a
vertebra's 8 box corners, mTRE over its voxels) and the summary statistics of
their result tables (mean, standard deviation, median, success counts,
capture range).")
itk_module(SpineRegEvaluation
  DEPENDS
    SpineRegCore
    ITKCommon
    ITKTransform
  TEST_DEPENDS
    ITKGoogleTest
  DESCRIPTION "${DOCUMENTATION}")
