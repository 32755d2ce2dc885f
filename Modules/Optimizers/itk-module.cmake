set(DOCUMENTATION "SpineReg optimisers: (mu/mu_w, lambda)-CMA-ES with IPOP restarts (a pure
Eigen core and an ITK v4 optimiser adapter), and population evaluators that
compute a batch of independent cost values serially, on threads (one metric
clone per thread) or on MPI ranks (OpenMPI, optional).")
itk_module(SpineRegOptimizers
  DEPENDS
    ITKCommon
    ITKOptimizersv4
  TEST_DEPENDS
    ITKTestKernel
    ITKGoogleTest
    ITKTransform
    ITKMetricsv4
  DESCRIPTION "${DOCUMENTATION}")
