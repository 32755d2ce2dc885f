/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkDRRImageFilter.h"

#include <algorithm>
#include <cstdlib>
#include <cstring>
#include <new>
#include <ostream>
#ifdef __linux__
#  include <sys/mman.h>
#endif

namespace itk
{
namespace DRRImageFilterDetail
{
void
AttenuationBuffer::Free::operator()(void * p) const
{
  std::free(p);
}

void
AttenuationBuffer::Resize(std::size_t count, std::size_t elementSize)
{
  if (count == m_Count && elementSize == m_ElementSize && m_Data)
  {
    return;
  }
  this->Clear();
  constexpr std::size_t alignment = std::size_t{ 2 } << 20; // a huge page
  const std::size_t     bytes =
    (Lead + std::max<std::size_t>(count, 1) * elementSize + alignment - 1) / alignment * alignment;
  void * p = std::aligned_alloc(alignment, bytes);
  if (p == nullptr)
  {
    throw std::bad_alloc();
  }
#ifdef __linux__
  madvise(p, bytes, MADV_HUGEPAGE); // advice only: no error if refused
#endif
  std::memset(p, 0, Lead);
  m_Data.reset(p);
  m_Count = count;
  m_ElementSize = elementSize;
}

void
AttenuationBuffer::Clear()
{
  m_Data.reset();
  m_Count = 0;
  m_ElementSize = 0;
}
} // namespace DRRImageFilterDetail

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
