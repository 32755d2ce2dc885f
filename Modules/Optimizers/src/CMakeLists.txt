set(SpineRegOptimizers_SRCS
  itkCMAEvolutionStrategyCore.cxx
  itkPopulationEvaluators.cxx
  itkCMAEvolutionStrategyOptimizerv4.cxx
  itkBestNeighborOptimizerv4.cxx
  itkParameterSubsetMetric.cxx
  itkSpineRegMPIContext.cxx
  )
# MPI is optional: with it the MPI population evaluator and MPIContext talk
# to other ranks; without it MPIContext is a one-process context and asking
# for the MPI evaluator throws.
find_package(MPI COMPONENTS C QUIET)
if(SPINEREG_STANDALONE)
  spinereg_module_add_library(SpineRegOptimizers ${SpineRegOptimizers_SRCS})
else()
  itk_module_add_library(SpineRegOptimizers ${SpineRegOptimizers_SRCS})
endif()
if(MPI_C_FOUND)
  message(STATUS "SpineRegOptimizers: MPI found (${MPI_C_LIBRARIES}); building the MPI population evaluator")
  target_link_libraries(SpineRegOptimizers PRIVATE MPI::MPI_C)
  # Only the C API is used: keep the deprecated C++ bindings out.
  set_property(SOURCE itkSpineRegMPIContext.cxx APPEND PROPERTY COMPILE_DEFINITIONS
    SPINEREG_HAS_MPI=1 OMPI_SKIP_MPICXX=1 MPICH_SKIP_MPICXX=1)
  set(SPINEREG_HAS_MPI 1 CACHE INTERNAL "SpineRegOptimizers was built with MPI")
else()
  message(STATUS "SpineRegOptimizers: MPI not found; the MPI population evaluator is disabled")
  set(SPINEREG_HAS_MPI 0 CACHE INTERNAL "SpineRegOptimizers was built with MPI")
endif()
