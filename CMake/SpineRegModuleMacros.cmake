# Helpers for the standalone build (no ITKModuleExternal.cmake in Debian's ITK).
#
# Each Modules/<Name>/itk-module.cmake holds an ordinary itk_module(...) call.
# We read it with a stand-in itk_module() macro, keep the dependencies on other
# SpineReg modules (ITK's own modules all come with ${ITK_LIBRARIES}), sort the
# modules so dependencies come first, and add them. Inside an ITK source tree
# none of this is used: ITK's own itk_module_impl() path takes over.

macro(itk_module _name)
  cmake_parse_arguments(_spr "EXCLUDE_FROM_DEFAULT;ENABLE_SHARED" "DESCRIPTION"
    "DEPENDS;PRIVATE_DEPENDS;COMPILE_DEPENDS;TEST_DEPENDS;FACTORY_NAMES" ${ARGN})
  set(_spr_module_name ${_name})
  set(_spr_module_deps ${_spr_DEPENDS} ${_spr_PRIVATE_DEPENDS} ${_spr_COMPILE_DEPENDS})
  set(_spr_module_test_deps ${_spr_TEST_DEPENDS})
endmacro()

function(_spinereg_visit mod)
  if(_spr_visited_${mod})
    return()
  endif()
  set(_spr_visited_${mod} 1 PARENT_SCOPE)
  foreach(dep IN LISTS _spr_deps_${mod})
    if(DEFINED _spr_dir_${dep})
      _spinereg_visit(${dep})
      set(_spr_visited_${dep} 1 PARENT_SCOPE)
      set(_spr_order ${_spr_order} PARENT_SCOPE)
    endif()
  endforeach()
  list(APPEND _spr_order ${mod})
  set(_spr_order ${_spr_order} PARENT_SCOPE)
endfunction()

# Adds every module found under DIR, dependencies first. Modules whose
# itk-module.cmake names an unavailable optional dependency can opt out by
# setting SPINEREG_MODULE_<Name>_DISABLED in their folder's options.cmake.
macro(spinereg_add_all_modules dir)
  file(GLOB _spr_meta RELATIVE "${dir}" "${dir}/*/itk-module.cmake")
  list(SORT _spr_meta)
  set(_spr_all "")
  foreach(_m IN LISTS _spr_meta)
    get_filename_component(_d "${dir}/${_m}" DIRECTORY)
    include("${dir}/${_m}")
    set(_spr_dir_${_spr_module_name} "${_d}")
    set(_spr_deps_${_spr_module_name} ${_spr_module_deps})
    list(APPEND _spr_all ${_spr_module_name})
  endforeach()
  set(_spr_order "")
  # SPINEREG_ENABLE_MODULES (e.g. "SpineRegProjection") builds only those
  # modules and what they depend on; empty builds everything.
  set(_spr_roots ${_spr_all})
  if(SPINEREG_ENABLE_MODULES)
    set(_spr_roots ${SPINEREG_ENABLE_MODULES})
  endif()
  foreach(_m IN LISTS _spr_roots)
    if(NOT DEFINED _spr_dir_${_m})
      message(FATAL_ERROR "SPINEREG_ENABLE_MODULES names unknown module ${_m}; known: ${_spr_all}")
    endif()
    _spinereg_visit(${_m})
  endforeach()
  list(REMOVE_DUPLICATES _spr_order)
  set(SPINEREG_MODULES "")
  foreach(_m IN LISTS _spr_order)
    set(${_m}_SPINEREG_DEPENDS "")
    foreach(dep IN LISTS _spr_deps_${_m})
      if(DEFINED _spr_dir_${dep})
        list(APPEND ${_m}_SPINEREG_DEPENDS ${dep})
      endif()
    endforeach()
    message(STATUS "SpineReg module ${_m} (depends: ${${_m}_SPINEREG_DEPENDS})")
    add_subdirectory("${_spr_dir_${_m}}" "${PROJECT_BINARY_DIR}/Modules/${_m}")
    list(APPEND SPINEREG_MODULES ${_m})
  endforeach()
endmacro()

# Called from Modules/<Name>/CMakeLists.txt in the standalone build.
macro(spinereg_module_impl)
  set(_mod ${PROJECT_NAME})
  if(EXISTS ${PROJECT_SOURCE_DIR}/src/CMakeLists.txt)
    add_subdirectory(src)
  endif()
  if(BUILD_TESTING AND EXISTS ${PROJECT_SOURCE_DIR}/test/CMakeLists.txt)
    add_subdirectory(test)
  endif()
endmacro()

# spinereg_module_add_library(<Module> sources...): a shared library whose
# public include directory is the module's include/ folder.
function(spinereg_module_add_library mod)
  add_library(${mod} SHARED ${ARGN})
  target_include_directories(${mod} PUBLIC
    $<BUILD_INTERFACE:${${mod}_SOURCE_DIR}/include>
    $<INSTALL_INTERFACE:include/SpineReg>)
  target_link_libraries(${mod} PUBLIC ${${mod}_SPINEREG_DEPENDS} ${ITK_LIBRARIES} Eigen3::Eigen Threads::Threads)
  # <Module>Export.h with <Module>_EXPORT, as itk_module_impl() generates it.
  include(GenerateExportHeader)
  generate_export_header(${mod} EXPORT_MACRO_NAME ${mod}_EXPORT EXPORT_FILE_NAME ${PROJECT_BINARY_DIR}/${mod}Export.h)
  target_include_directories(${mod} PUBLIC $<BUILD_INTERFACE:${PROJECT_BINARY_DIR}>)
  install(TARGETS ${mod} EXPORT SpineRegTargets LIBRARY DESTINATION lib ARCHIVE DESTINATION lib RUNTIME DESTINATION bin)
  install(DIRECTORY ${${mod}_SOURCE_DIR}/include/ DESTINATION include/SpineReg)
  # The generated export header: every public header of the module includes it.
  install(FILES ${PROJECT_BINARY_DIR}/${mod}Export.h DESTINATION include/SpineReg)
endfunction()

# Header-only module (no src/): an INTERFACE target carrying the include dir.
function(spinereg_module_add_interface mod)
  add_library(${mod} INTERFACE)
  target_include_directories(${mod} INTERFACE $<BUILD_INTERFACE:${${mod}_SOURCE_DIR}/include>
    $<INSTALL_INTERFACE:include/SpineReg>)
  target_link_libraries(${mod} INTERFACE ${${mod}_SPINEREG_DEPENDS} ${ITK_LIBRARIES} Eigen3::Eigen)
endfunction()

# spinereg_add_gtest_driver(<Module> LIBRARIES libs... SOURCES files...)
# One GoogleTest executable per module; each TEST becomes a CTest test named
# <Module>.<Suite>.<Name> and carries the label "unit".
function(spinereg_add_gtest_driver mod)
  cmake_parse_arguments(_g "" "" "LIBRARIES;SOURCES" ${ARGN})
  set(exe ${mod}GTestDriver)
  add_executable(${exe} ${_g_SOURCES})
  target_link_libraries(${exe} PRIVATE ${mod} ${_g_LIBRARIES} GTest::gtest GTest::gtest_main)
  target_include_directories(${exe} PRIVATE ${SPINEREG_SOURCE_DIR}/Testing/Helpers)
  gtest_discover_tests(${exe} TEST_PREFIX "${mod}." DISCOVERY_MODE PRE_TEST
    PROPERTIES LABELS "unit" DISCOVERY_TIMEOUT 60)
endfunction()

# spinereg_add_classic_test_driver(<Module> LIBRARIES libs... TESTS names...)
# A classic ITK test driver (create_test_sourcelist + ITK's TestDriver
# fragments); add tests with spinereg_add_classic_test().
function(spinereg_add_classic_test_driver mod)
  cmake_parse_arguments(_c "" "" "LIBRARIES;TESTS" ${ARGN})
  set(CMAKE_TESTDRIVER_BEFORE_TESTMAIN "#include \"itkTestDriverBeforeTest.inc\"")
  set(CMAKE_TESTDRIVER_AFTER_TESTMAIN "#include \"itkTestDriverAfterTest.inc\"")
  set(_srcs "")
  foreach(t IN LISTS _c_TESTS)
    list(APPEND _srcs ${t}.cxx)
  endforeach()
  create_test_sourcelist(_all ${mod}TestDriver.cxx ${_srcs}
    EXTRA_INCLUDE itkTestDriverIncludeRequiredIOFactories.h
    FUNCTION ProcessArgumentsAndRegisterRequiredFactories)
  add_executable(${mod}TestDriver ${_all})
  target_link_libraries(${mod}TestDriver PRIVATE ${mod} ${_c_LIBRARIES} ${ITKTestKernel_LIBRARIES})
  target_include_directories(${mod}TestDriver PRIVATE ${SPINEREG_SOURCE_DIR}/Testing/Helpers)
endfunction()

function(spinereg_add_classic_test)
  cmake_parse_arguments(_t "" "NAME;MODULE" "COMMAND" ${ARGN})
  add_test(NAME ${_t_MODULE}.${_t_NAME} COMMAND ${_t_MODULE}TestDriver ${_t_COMMAND})
  set_tests_properties(${_t_MODULE}.${_t_NAME} PROPERTIES LABELS "unit")
endfunction()
