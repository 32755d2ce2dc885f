# Tutorial programs. Each folder is a standalone project too: its
# CMakeLists.txt calls spinereg_example() (SpineRegExample.cmake, beside this
# file), which finds ITK and SpineReg when they are not targets already; inside
# this tree they are, and each example also runs as a CTest test on the small
# phantom.
file(GLOB _spinereg_examples RELATIVE ${CMAKE_CURRENT_SOURCE_DIR} ${CMAKE_CURRENT_SOURCE_DIR}/[0-9][0-9]_*/CMakeLists.txt)
list(SORT _spinereg_examples)
foreach(_f IN LISTS _spinereg_examples)
  get_filename_component(_d ${_f} DIRECTORY)
  add_subdirectory(${_d})
endforeach()
