# ITK Python wrapping of SpineReg's public classes.
#
# Active only inside an ITK source build with ITK_WRAP_PYTHON=ON (the
# itk_wrap_* macros come from ITK's WrapITK). Debian's ITK 5.2 has no wrapping,
# so the standalone build skips this folder; see README.md, "Building inside ITK".
if(NOT ITK_WRAP_PYTHON OR NOT COMMAND itk_wrap_module)
  return()
endif()
foreach(_m SpineRegProjection SpineRegPhantom)
  itk_wrap_module(${_m})
  set(WRAPPER_SUBMODULE_ORDER "")
  itk_auto_load_submodules_from(${CMAKE_CURRENT_SOURCE_DIR}/${_m})
  itk_end_wrap_module()
endforeach()
