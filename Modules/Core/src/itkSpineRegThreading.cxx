/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkSpineRegThreading.h"

namespace itk
{
namespace spinereg
{
MultiThreaderBase::Pointer
MakeThreader(unsigned int workUnits)
{
  auto threader = MultiThreaderBase::New();
  if (workUnits > 0)
  {
    threader->SetMaximumNumberOfThreads(workUnits);
    threader->SetNumberOfWorkUnits(workUnits);
  }
  return threader;
}
} // namespace spinereg
} // namespace itk
