set(DOCUMENTATION "SpineReg volume-gradient 2D/3D registration (Wein, Roeper and Navab 2005):
gradient volume with significant-voxel list and empty-block octree, volume
gradient rendering (VGR), volume gradient correlation (VGC), ray-cast DRR
gradients (VRT), gradient similarities, best-neighbour optimiser and the
RegisterXRay() driver.")
itk_module(SpineRegVolumeGradient
  DEPENDS
    SpineRegCore
    SpineRegOptimizers
    ITKCommon
    ITKTransform
    ITKOptimizersv4
  TEST_DEPENDS
    ITKTestKernel
    ITKGoogleTest
  DESCRIPTION "${DOCUMENTATION}")
