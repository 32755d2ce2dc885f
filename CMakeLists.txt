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

find_package(ITK 5.2 REQUIRED COMPONENTS
  ITKCommon ITKIOImageBase ITKIONIFTI ITKIOMeta ITKIONRRD ITKIOPNG ITKIOGDCM
  ITKIOTransformBase ITKIOTransformInsightLegacy ITKIOTransformHDF5 ITKIOTransformMatlab
  ITKTransform ITKImageGrid ITKImageFunction ITKImageIntensity ITKImageFilterBase
  ITKSmoothing ITKImageGradient ITKImageStatistics ITKImageSources ITKThresholding
  ITKRegistrationMethodsv4 ITKMetricsv4 ITKOptimizersv4 ITKOptimizers ITKTestKernel ITKGoogleTest)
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
  add_subdirectory(Wrapping)
endif()
if(EXISTS ${PROJECT_SOURCE_DIR}/Testing/CMakeLists.txt)
  add_subdirectory(Testing)
endif()
