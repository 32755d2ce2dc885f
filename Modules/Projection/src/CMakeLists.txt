set(SpineRegProjection_SRCS
  itkDRRImageFilter.cxx
  itkSpineRegDRR.cxx
  )
if(SPINEREG_STANDALONE)
  spinereg_module_add_library(SpineRegProjection ${SpineRegProjection_SRCS})
else()
  itk_module_add_library(SpineRegProjection ${SpineRegProjection_SRCS})
endif()
