/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkDRRImageFilter.h"

#include <ostream>

namespace itk
{
std::ostream &
operator<<(std::ostream & out, const DRRImageFilterEnums::Method value)
{
  switch (value)
  {
    case DRRImageFilterEnums::Method::Siddon:
      return out << "itk::DRRImageFilterEnums::Method::Siddon";
    case DRRImageFilterEnums::Method::Trilinear:
      return out << "itk::DRRImageFilterEnums::Method::Trilinear";
  }
  return out << "INVALID VALUE FOR itk::DRRImageFilterEnums::Method";
}

template class DRRImageFilter<Image<float, 3>, Image<float, 2>>;
template class DRRImageFilter<Image<short, 3>, Image<float, 2>>;
} // namespace itk
