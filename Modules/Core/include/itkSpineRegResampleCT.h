/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkSpineRegResampleCT_h
#define itkSpineRegResampleCT_h

#include "SpineRegCoreExport.h"
#include "itkSpineRegTypes.h"

namespace itk
{
namespace spinereg
{
/** A thick-voxel CT on a finer grid: where the CT's spacing exceeds
 * maxSpacingMM along an axis, the CT (trilinear; air, -1000 HU, outside) and
 * its label map (nearest neighbour) are resampled to maxSpacingMM along that
 * axis, over the index box of the labels registered (`level`, or every
 * label for 0) grown by marginVoxels voxels of the CT, or over the whole CT
 * without a label map. The direction and the box's outer voxel edges are
 * kept, the fine voxels centred in it. Returns false (the outputs left
 * null) when the CT is fine enough or maxSpacingMM is 0; throws for a
 * negative or non-finite maxSpacingMM, a label map that does not match the
 * CT (CheckLabelMapMatches) or an absent level. The registration
 * routes that splat or fit the CT's voxels (VGC, NVGC, the Gaussian prior)
 * move off the truth on a 3 mm grid (docs/xray.md). */
SpineRegCore_EXPORT bool
ResampleCoarseCT(const CTImageType *       ct,
                 const LabelImageType *    labels,
                 int                       level,
                 double                    maxSpacingMM,
                 unsigned                  marginVoxels,
                 unsigned                  threads,
                 CTImageType::Pointer &    fineCT,
                 LabelImageType::Pointer & fineLabels);

} // namespace spinereg
} // namespace itk

#endif
