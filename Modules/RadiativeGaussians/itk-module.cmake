set(DOCUMENTATION "SpineReg radiative Gaussians (RadGS-Reg route): a set of 3D Gaussians
(density, centre, quaternion, log-scales), its voxelizer (RadiativeGaussianSource),
an exact closed-form X-ray line-integral rasterizer with analytic gradients
(RadiativeGaussianProjector), prior fitting to a CT vertebra, reconstruction from
biplanar X-rays and 3D/3D registration of the reconstruction to the CT.")
itk_module(SpineRegRadiativeGaussians
  DEPENDS
    SpineRegCore
    ITKCommon
    ITKImageSources
    ITKRegistrationMethodsv4
    ITKMetricsv4
    ITKOptimizersv4
  TEST_DEPENDS
    ITKGoogleTest
  DESCRIPTION "${DOCUMENTATION}")
