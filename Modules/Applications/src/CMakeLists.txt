# The spinereg executable: its commands, split by command and concern.
set(_spinereg_cli_srcs
  spinereg.cxx
  spineregArguments.cxx
  spineregGeometryCommands.cxx
  spineregPhantomCommands.cxx
  spineregProjectionCommands.cxx
  spineregDemoCommand.cxx
  spineregDemoFigures.cxx
  spineregRegisterCommands.cxx
  spineregEvaluateCommand.cxx
  spineregEvaluateProtocol.cxx
  spineregEvaluateRigid.cxx
  spineregEvaluateXRay.cxx
  spineregEvaluateUS.cxx
  spineregEvaluateGaussian.cxx
  spineregGroupwiseCommands.cxx
  spineregEvaluateGroupwise.cxx
  spineregReport.cxx
  )
add_executable(spinereg ${_spinereg_cli_srcs})
target_include_directories(spinereg PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(spinereg PRIVATE ${SpineRegApplications_SPINEREG_DEPENDS} ${ITK_LIBRARIES} nlohmann_json::nlohmann_json
  ITKniftiio) # nifti_set_debug_level: libnifti prints its own errors otherwise
install(TARGETS spinereg RUNTIME DESTINATION bin)
# The demo adds 3D renderings and world-space surfaces when the optional
# Visualization module (VTK 9) is configured, through a plugin that spinereg
# loads at that stage only (spineregDemoSurfaces.h): linked to spinereg, VTK's
# shared libraries made every command's start-up some 40 % slower. Generator
# expressions, because that module is added after this one.
add_library(spinereg_demo_surfaces MODULE spineregDemoSurfaces.cxx)
target_include_directories(spinereg_demo_surfaces PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(spinereg_demo_surfaces PRIVATE ${SpineRegApplications_SPINEREG_DEPENDS} ${ITK_LIBRARIES}
  $<TARGET_NAME_IF_EXISTS:SpineRegVisualization>)
target_compile_definitions(spinereg_demo_surfaces PRIVATE
  $<$<TARGET_EXISTS:SpineRegVisualization>:SPINEREG_HAVE_VISUALIZATION>)
target_link_libraries(spinereg PRIVATE ${CMAKE_DL_LIBS})
add_dependencies(spinereg spinereg_demo_surfaces)
install(TARGETS spinereg_demo_surfaces LIBRARY DESTINATION lib)
