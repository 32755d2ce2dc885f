# The spinereg executable: one translation unit per command group.
set(_spinereg_cli_srcs
  spinereg.cxx
  spineregArguments.cxx
  spineregGeometryCommands.cxx
  spineregPhantomCommands.cxx
  spineregProjectionCommands.cxx
  spineregDemoCommand.cxx
  spineregRegisterCommands.cxx
  spineregEvaluateCommand.cxx
  spineregGroupwiseCommands.cxx
  spineregReport.cxx
  )
add_executable(spinereg ${_spinereg_cli_srcs})
target_include_directories(spinereg PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(spinereg PRIVATE ${SpineRegApplications_SPINEREG_DEPENDS} ${ITK_LIBRARIES} nlohmann_json::nlohmann_json)
install(TARGETS spinereg RUNTIME DESTINATION bin)
