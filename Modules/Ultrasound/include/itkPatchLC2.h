/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkPatchLC2_h
#define itkPatchLC2_h

#include "SpineRegUltrasoundExport.h"
#include "itkLC2Moments.h"
#include "itkMultiThreaderBase.h"

#include <vector>

namespace itk
{
namespace spinereg
{
/** \brief Patch-wise LC2 (Wein 2008) from one simulation's per-voxel buffers.
 *
 * Fills the 16 LC2Moments channels per voxel from the simulation's labels
 * (UltrasoundVoxelClass), the mapped CT p, the reflection R and the
 * ultrasound U (p and U shifted by pShift, uShift so that the float sums stay
 * well conditioned), box-filters each channel over (2 radius + 1)^3 windows,
 * fits LC2 (ComputeLC2FromMoments) in every patch centred on a voxel of the
 * stride grid that has at least half its window inside the field of view, and
 * returns the mean patch LC2 weighted by each patch's ultrasound standard
 * deviation (0 when no patch is valid). The reduction runs in a fixed order:
 * the same value for any number of threads. Used by LC2Metric and
 * GroupwiseLC2Metric.
 * \param u, p, r, label the evaluation-grid buffers (size[0] size[1] size[2] voxels, x fastest)
 * \param size the evaluation grid size
 * \param pShift, uShift subtracted from p and u before accumulation
 * \param radius patch half-width in voxels
 * \param stride patch-centre spacing in voxels (0: max(1, radius))
 * \param uBone the (shifted) ultrasound value of bone-interface voxels
 * \param threader runs the box filter and the patch fits
 * \param channels work buffer (16 floats per voxel), reused between calls
 * \ingroup SpineRegUltrasound */
SpineRegUltrasound_EXPORT double
ComputePatchLC2(const float *         u,
                const float *         p,
                const float *         r,
                const unsigned char * label,
                const long            size[3],
                float                 pShift,
                float                 uShift,
                long                  radius,
                long                  stride,
                double                uBone,
                MultiThreaderBase *   threader,
                std::vector<float> &  channels);

} // namespace spinereg
} // namespace itk

#endif
