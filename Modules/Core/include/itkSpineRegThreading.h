/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkSpineRegThreading_h
#define itkSpineRegThreading_h

#include "SpineRegCoreExport.h"
#include "itkMultiThreaderBase.h"

namespace itk
{
namespace spinereg
{
/** A threader of ITK's default kind with `workUnits` threads and work units
 * (0: ITK's global default), for filters and metrics that split their loops
 * with ParallelizeArray / ParallelizeImageRegion. */
SpineRegCore_EXPORT MultiThreaderBase::Pointer
                    MakeThreader(unsigned int workUnits);
} // namespace spinereg
} // namespace itk

#endif
