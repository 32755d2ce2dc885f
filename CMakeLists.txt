cmake_minimum_required(VERSION 3.16)
# SpineReg: registration of a preoperative spine CT to intraoperative X-ray,
# ultrasound and biplanar-Gaussian reconstructions, as ITK classes.
#
# Two ways to build these files:
#  * standalone (this file's main path): against an installed ITK 5.2 such as
#    Debian's libinsighttoolkit5-dev, which ships no ITKModuleExternal.cmake;
#  * inside an ITK source tree, where each Modules/<Name> is an ITK module
#    (see README.md, "Building inside ITK").
project(SpineReg VERSION 0.1.0 LANGUAGES C CXX)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bin)
set(CMAKE_LIBRARY_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/lib)
set(CMAKE_ARCHIVE_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/lib)
# Installed, the programs and libraries find SpineReg's libraries beside them
# (<prefix>/lib) whatever the prefix.
if(NOT DEFINED CMAKE_INSTALL_RPATH)
  set(CMAKE_INSTALL_RPATH "$ORIGIN/../lib")
endif()

option(BUILD_TESTING "Build the unit and integration tests" ON)
option(SPINEREG_USE_SANITIZERS "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(SPINEREG_BUILD_EXAMPLES "Build the tutorial programs in Examples/" ON)
option(SPINEREG_BUILD_BENCHMARKS "Build the benchmark programs in Testing/Benchmarks" ON)

set(SPINEREG_STANDALONE 1)
set(SPINEREG_SOURCE_DIR ${PROJECT_SOURCE_DIR})
list(APPEND CMAKE_MODULE_PATH ${PROJECT_SOURCE_DIR}/CMake)

if(SPINEREG_USE_SANITIZERS)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()
if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
  add_compile_options(-Wall -Wextra -Wno-unused-parameter)
endif()

set(SPINEREG_ITK_COMPONENTS
  ITKCommon ITKIOImageBase ITKIONIFTI ITKIOMeta ITKIONRRD ITKIOPNG ITKIOGDCM
  ITKIOTransformBase ITKIOTransformInsightLegacy ITKIOTransformHDF5 ITKIOTransformMatlab
  ITKTransform ITKImageGrid ITKImageFunction ITKImageIntensity ITKImageFilterBase
  ITKSmoothing ITKImageGradient ITKImageStatistics ITKImageSources ITKThresholding
  ITKRegistrationMethodsv4 ITKMetricsv4 ITKOptimizersv4 ITKOptimizers ITKTestKernel ITKGoogleTest)
find_package(ITK 5.2 REQUIRED COMPONENTS ${SPINEREG_ITK_COMPONENTS})
include(${ITK_USE_FILE})
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(nlohmann_json 3.2 REQUIRED)
find_package(Threads REQUIRED)

if(BUILD_TESTING)
  enable_testing()
  include(CTest)
  find_package(GTest REQUIRED)
  include(GoogleTest)
endif()

include(SpineRegModuleMacros)
spinereg_add_all_modules(${PROJECT_SOURCE_DIR}/Modules)

# SpineRegConfig.cmake for find_package(SpineReg), in the build tree and on install.
export(EXPORT SpineRegTargets FILE ${PROJECT_BINARY_DIR}/SpineRegTargets.cmake)
set(_spinereg_config "include(CMakeFindDependencyMacro)
# ITK's targets carry no include directories: its use file sets them (and
# registers the IO factories of these components, the ones SpineReg links).
find_dependency(ITK 5.2 COMPONENTS ${SPINEREG_ITK_COMPONENTS})
include(\${ITK_USE_FILE})
find_dependency(Eigen3 3.3 NO_MODULE)
find_dependency(nlohmann_json 3.2)
find_dependency(Threads)
include(\${CMAKE_CURRENT_LIST_DIR}/SpineRegTargets.cmake)
set(SpineReg_MODULES \"${SPINEREG_MODULES}\")
")
file(WRITE ${PROJECT_BINARY_DIR}/SpineRegConfig.cmake "${_spinereg_config}")
install(EXPORT SpineRegTargets DESTINATION lib/cmake/SpineReg)
install(FILES ${PROJECT_BINARY_DIR}/SpineRegConfig.cmake DESTINATION lib/cmake/SpineReg)

if(SPINEREG_BUILD_EXAMPLES AND EXISTS ${PROJECT_SOURCE_DIR}/Examples/CMakeLists.txt)
  add_subdirectory(Examples)
endif()
if(ITK_WRAP_PYTHON)
  # Wrapping/*.wrap: WrapITK wrappers, only for builds inside an ITK source
  # tree with ITK_WRAP_PYTHON (Wrapping/README.md).
  add_subdirectory(Wrapping)
endif()

# The `spinereg` Python module (pybind11, Wrapping/Python; docs/python.md):
# on by default when Python 3 (interpreter and development files) and
# pybind11 are found. Debian's interpreter is preferred when it is there.
if(NOT DEFINED Python3_EXECUTABLE AND EXISTS /usr/bin/python3)
  set(Python3_EXECUTABLE /usr/bin/python3 CACHE FILEPATH "Python 3 interpreter of the spinereg module")
endif()
find_package(Python3 COMPONENTS Interpreter Development QUIET)
if(Python3_FOUND)
  find_package(pybind11 2.6 CONFIG QUIET)
endif()
if(Python3_FOUND AND pybind11_FOUND)
  set(_spinereg_python_default ON)
else()
  set(_spinereg_python_default OFF)
  message(STATUS "SpineReg: Python module off (needs Python 3 with its development files and pybind11: "
    "apt-get install pybind11-dev python3-pybind11 python3-dev)")
endif()
option(SPINEREG_BUILD_PYTHON "Build the spinereg Python module (pybind11)" ${_spinereg_python_default})
if(SPINEREG_BUILD_PYTHON)
  if(NOT (Python3_FOUND AND pybind11_FOUND))
    message(FATAL_ERROR "SPINEREG_BUILD_PYTHON is ON but Python 3 (Interpreter, Development) or pybind11 was not found")
  endif()
  add_subdirectory(Wrapping/Python)
endif()
if(EXISTS ${PROJECT_SOURCE_DIR}/Testing/CMakeLists.txt)
  add_subdirectory(Testing)
endif()
