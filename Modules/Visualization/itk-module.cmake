set(DOCUMENTATION "SpineReg visualization (optional, needs VTK 9): vertebra surfaces
extracted from a label map (discrete flying edges, windowed-sinc smoothing,
quadric decimation), placed in world space through a registration result and
written as .vtp/.stl, and off-screen 3D renderings for reports. Configured only
when VTK 9 is found; nothing else depends on it.")
itk_module(SpineRegVisualization
  DEPENDS
    SpineRegCore
  TEST_DEPENDS
    ITKGoogleTest
  EXCLUDE_FROM_DEFAULT
  DESCRIPTION "${DOCUMENTATION}")
