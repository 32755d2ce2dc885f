# The installed package, as a user's own CMake project meets it (label install).
if(NOT BUILD_TESTING OR NOT TARGET spinereg OR NOT TARGET SpineRegVolumeGradient OR NOT TARGET SpineRegPhantom)
  return()
endif()
add_test(NAME SpineReg.Install.ConsumerProject
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/check_install.sh ${PROJECT_BINARY_DIR}
          ${CMAKE_CURRENT_SOURCE_DIR}/consumer ${CMAKE_CURRENT_BINARY_DIR}/work)
set_tests_properties(SpineReg.Install.ConsumerProject PROPERTIES LABELS "install" TIMEOUT 600)
