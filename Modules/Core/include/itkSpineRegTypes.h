/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkSpineRegTypes_h
#define itkSpineRegTypes_h

#include "itkImage.h"
#include "itkEuler3DTransform.h"

namespace itk
{
namespace spinereg
{
/** CT volumes in Hounsfield units. */
using CTImageType = Image<float, 3>;
/** Vertebra label maps: 0 background, one integer per vertebra. The phantom
 * follows the VerSe convention (L1 = 20 ... L5 = 24). */
using LabelPixelType = unsigned char;
using LabelImageType = Image<LabelPixelType, 3>;
/** X-ray images (line integrals) and DRRs. */
using ProjectionImageType = Image<float, 2>;
/** Rigid poses: rotation angles in radians, translation in mm, about a centre. */
using RigidTransformType = Euler3DTransform<double>;
} // namespace spinereg
} // namespace itk

#endif
