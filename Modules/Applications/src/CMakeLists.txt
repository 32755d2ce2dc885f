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
# Visualization module (VTK 9) is configured; generator expressions, because
# that module is added after this one.
target_link_libraries(spinereg PRIVATE $<TARGET_NAME_IF_EXISTS:SpineRegVisualization>)
target_compile_definitions(spinereg PRIVATE $<$<TARGET_EXISTS:SpineRegVisualization>:SPINEREG_HAVE_VISUALIZATION>)
