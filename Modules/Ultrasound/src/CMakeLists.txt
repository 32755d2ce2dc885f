set(SpineRegUltrasound_SRCS
  itkLC2Moments.cxx
  itkPatchLC2.cxx
  itkUltrasoundProbeGeometry.cxx
  itkLC2EvaluationGrid.cxx
  itkLC2Evaluation.cxx
  itkUltrasoundSimulationKernel.cxx
  itkUltrasoundSimulationKernelResample.cxx
  itkUltrasoundSimulationKernelMarch.cxx
  itkUltrasoundSimulationKernelAVX2.cxx
  itkUltrasoundSimulationFilter.cxx
  itkLC2Metric.cxx
  itkSpineRegUltrasoundRegistration.cxx
  itkUltrasoundRigidRegistrationMethod.cxx
  )
if(SPINEREG_STANDALONE)
  spinereg_module_add_library(SpineRegUltrasound ${SpineRegUltrasound_SRCS})
else()
  itk_module_add_library(SpineRegUltrasound ${SpineRegUltrasound_SRCS})
endif()
