# The `spinereg` Python package: a pure-Python layer (spinereg/__init__.py:
# keyword options, case reading, evaluation helpers) over one pybind11
# extension, spinereg._spinereg (src/spineregPython*.cxx, split by library part).
#
# Build tree: ${PROJECT_BINARY_DIR}/python/spinereg, so that
#   PYTHONPATH=build/python /usr/bin/python3 -c "import spinereg"
# works; `cmake --install` puts the package in the interpreter's
# site-packages (Debian: dist-packages) under CMAKE_INSTALL_PREFIX.
set(_py_out ${PROJECT_BINARY_DIR}/python/spinereg)

# NO_EXTRAS: no link-time optimisation (it doubled the link time for nothing
# measurable: the work is in the libraries).
pybind11_add_module(_spinereg MODULE NO_EXTRAS
  src/spineregPython.cxx
  src/spineregPythonCommon.cxx
  src/spineregPythonImages.cxx
  src/spineregPythonGeometry.cxx
  src/spineregPythonSimulation.cxx
  src/spineregPythonXRay.cxx
  src/spineregPythonUltrasound.cxx
  src/spineregPythonGaussian.cxx)
target_link_libraries(_spinereg PRIVATE
  SpineRegCore SpineRegProjection SpineRegPhantom SpineRegVolumeGradient
  SpineRegUltrasound SpineRegGroupwise SpineRegRadiativeGaussians ${ITK_LIBRARIES})
set_target_properties(_spinereg PROPERTIES
  LIBRARY_OUTPUT_DIRECTORY ${_py_out}
  CXX_VISIBILITY_PRESET hidden)
# Warnings of pybind11's own headers are not ours.
target_compile_options(_spinereg PRIVATE -Wno-missing-field-initializers)

foreach(_f __init__.py)
  configure_file(spinereg/${_f} ${_py_out}/${_f} COPYONLY)
endforeach()

# <prefix>/lib/python3.X/{dist,site}-packages, as the interpreter's own scheme
# names it (Debian's interpreter reads dist-packages under /usr and /usr/local).
if(NOT DEFINED SPINEREG_PYTHON_INSTALL_DIR)
  execute_process(
    COMMAND ${Python3_EXECUTABLE} -c
      "import sys, sysconfig; deb = 'deb_system' in sysconfig.get_scheme_names(); v = '%d.%d' % sys.version_info[:2]; print('lib/python%s/%s-packages' % (v, 'dist' if deb else 'site'))"
    OUTPUT_VARIABLE _py_site OUTPUT_STRIP_TRAILING_WHITESPACE)
  set(SPINEREG_PYTHON_INSTALL_DIR ${_py_site} CACHE STRING
    "Where `cmake --install` puts the spinereg package, relative to CMAKE_INSTALL_PREFIX")
endif()
# Installed, the module finds the SpineReg libraries in <prefix>/lib relative
# to itself, whatever prefix `cmake --install --prefix` is given.
file(RELATIVE_PATH _py_to_lib /p/${SPINEREG_PYTHON_INSTALL_DIR}/spinereg /p/lib)
# DT_RPATH (not RUNPATH), which the loader also applies to the libraries'
# own dependencies (SpineRegGroupwise -> SpineRegOptimizers).
set_target_properties(_spinereg PROPERTIES INSTALL_RPATH "\$ORIGIN/${_py_to_lib}")
target_link_options(_spinereg PRIVATE "LINKER:--disable-new-dtags")
install(TARGETS _spinereg LIBRARY DESTINATION ${SPINEREG_PYTHON_INSTALL_DIR}/spinereg)
install(FILES spinereg/__init__.py DESTINATION ${SPINEREG_PYTHON_INSTALL_DIR}/spinereg)

if(BUILD_TESTING)
  # pytest (python3-pytest) on the interpreter the module was built for.
  add_test(NAME SpineReg.Python.pytest
    COMMAND ${CMAKE_COMMAND} -E env PYTHONPATH=${PROJECT_BINARY_DIR}/python
      SPINEREG_CLI=$<TARGET_FILE:spinereg> SPINEREG_TEST_WORK=${CMAKE_CURRENT_BINARY_DIR}/pytest-work
      ${Python3_EXECUTABLE} -m pytest -q -p no:cacheprovider ${CMAKE_CURRENT_SOURCE_DIR}/test)
  set_tests_properties(SpineReg.Python.pytest PROPERTIES LABELS "python" TIMEOUT 600)
  # The tutorial on a small case (its plot only where matplotlib is installed).
  set(_ex ${CMAKE_CURRENT_BINARY_DIR}/example)
  add_test(NAME SpineReg.Python.Example
    COMMAND bash -c "set -e; \"$1\" phantom --out \"$2/case\" --size small --no-ultrasound >/dev/null; \
      PYTHONPATH=\"$3\" \"$4\" \"$5\" \"$2/case\" --out \"$2/overlay.png\" --tfm \"$2/T.tfm\"; test -s \"$2/T.tfm\""
      bash $<TARGET_FILE:spinereg> ${_ex} ${PROJECT_BINARY_DIR}/python ${Python3_EXECUTABLE}
      ${PROJECT_SOURCE_DIR}/Examples/Python/register_case.py)
  set_tests_properties(SpineReg.Python.Example PROPERTIES LABELS "python" TIMEOUT 300)
endif()
