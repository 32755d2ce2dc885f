# Integration tests, protocol checks and benchmarks. Each area lives in its
# own folder with a CMakeLists.txt that checks the targets it needs exist.
file(GLOB _spinereg_testing_dirs RELATIVE ${CMAKE_CURRENT_SOURCE_DIR} ${CMAKE_CURRENT_SOURCE_DIR}/*/CMakeLists.txt)
list(SORT _spinereg_testing_dirs)
foreach(_f IN LISTS _spinereg_testing_dirs)
  get_filename_component(_d ${_f} DIRECTORY)
  add_subdirectory(${_d})
endforeach()
