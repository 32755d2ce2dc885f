# Benchmark programs and scripts, one folder per area. Each folder's
# CMakeLists.txt checks that the targets it needs exist (only some modules
# may be enabled, see SPINEREG_ENABLE_MODULES) and returns quietly if not.
if(NOT SPINEREG_BUILD_BENCHMARKS)
  return()
endif()
file(GLOB _spinereg_benchmark_dirs RELATIVE ${CMAKE_CURRENT_SOURCE_DIR} ${CMAKE_CURRENT_SOURCE_DIR}/*/CMakeLists.txt)
list(SORT _spinereg_benchmark_dirs)
foreach(_f IN LISTS _spinereg_benchmark_dirs)
  get_filename_component(_d ${_f} DIRECTORY)
  add_subdirectory(${_d})
endforeach()
