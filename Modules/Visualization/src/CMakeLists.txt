set(SpineRegVisualization_SRCS
  itkSpineRegVertebraSurface.cxx
  itkSpineRegSurfaceRendering.cxx
  )
if(SPINEREG_STANDALONE)
  spinereg_module_add_library(SpineRegVisualization ${SpineRegVisualization_SRCS})
else()
  itk_module_add_library(SpineRegVisualization ${SpineRegVisualization_SRCS})
endif()
# VTK stays out of the public headers: linked privately, so users of the
# library (and of SpineRegConfig.cmake) need no find_package(VTK).
list(TRANSFORM SpineRegVisualization_VTK_COMPONENTS PREPEND "VTK::" OUTPUT_VARIABLE _spinereg_vtk_targets)
target_link_libraries(SpineRegVisualization PRIVATE ${_spinereg_vtk_targets})
find_package(X11 QUIET)
if(X11_FOUND)
  target_compile_definitions(SpineRegVisualization PRIVATE SPINEREG_VISUALIZATION_HAVE_X11)
  target_link_libraries(SpineRegVisualization PRIVATE X11::X11)
endif()
vtk_module_autoinit(TARGETS SpineRegVisualization MODULES ${_spinereg_vtk_targets})
