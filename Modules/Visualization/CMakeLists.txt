project(SpineRegVisualization)
# Optional module, like ITKUltrasound's VTK option: without VTK 9 it is
# skipped (no target, no tests) and nothing else changes.
set(SpineRegVisualization_VTK_COMPONENTS
  CommonCore CommonDataModel CommonTransforms FiltersCore FiltersGeneral FiltersSources
  IOXML IOGeometry RenderingCore RenderingOpenGL2)
find_package(VTK 9 QUIET COMPONENTS ${SpineRegVisualization_VTK_COMPONENTS})
if(NOT VTK_FOUND)
  message(STATUS "SpineRegVisualization: VTK 9 not found, module skipped (apt-get install libvtk9-dev)")
  return()
endif()
message(STATUS "SpineRegVisualization: VTK ${VTK_VERSION}")
if(SPINEREG_STANDALONE)
  spinereg_module_impl()
else()
  set(${PROJECT_NAME}_NO_SRC 1)
  itk_module_impl()
  add_subdirectory(src)
endif()
