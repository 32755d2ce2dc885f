/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkRadiativeGaussianImageLosses_h
#define itkRadiativeGaussianImageLosses_h

// Image losses with gradients on raw buffers (no ITK dependence): SSIM (2D or
// 3D, box window, "valid" windows only), L1, NCC, smoothed total variation, PSNR.
// Buffers are x-fastest arrays of dims[0] * dims[1] * dims[2] values (dims[2] = 1 for 2D).

#include "SpineRegRadiativeGaussiansExport.h"

#include <array>
#include <cstddef>
#include <vector>

namespace itk
{
namespace radgs
{
using Dims = std::array<int, 3>;

/** Mean SSIM of x against y over all windows of (2 radius + 1)^d voxels that lie
 * inside the grid (axes of size 1 get no window), with C1 = (0.01 range)^2 and
 * C2 = (0.03 range)^2. If gradX is not null it receives dSSIM/dx (same size as x).
 * Throws std::invalid_argument when no window fits.
 * \param x, y the two images.
 * \param dims grid size.
 * \param radius window radius in voxels (3 gives the usual 7-wide window).
 * \param range the data range L of the SSIM constants (> 0). */
SpineRegRadiativeGaussians_EXPORT double
SSIM(const float * x, const float * y, const Dims & dims, int radius, double range, std::vector<double> * gradX);

/** Mean |x - y| over the voxels where mask != 0 (all voxels when mask is null);
 * gradX (if not null) receives d/dx (sign(x - y) / count). */
SpineRegRadiativeGaussians_EXPORT double
MeanAbsoluteError(const float * x, const float * y, const unsigned char * mask, size_t n, std::vector<double> * gradX);

/** Normalised cross-correlation of x and y over the mask (null = all); gradX
 * receives dNCC/dx. Returns 0 (and a zero gradient) when either is constant. */
SpineRegRadiativeGaussians_EXPORT double
NormalizedCrossCorrelation(const float *         x,
                           const float *         y,
                           const unsigned char * mask,
                           size_t                n,
                           std::vector<double> * gradX);

/** Smoothed isotropic total variation mean over voxels of sqrt(|forward
 * differences / spacing|^2 + eps^2); gradX receives d/dx. */
SpineRegRadiativeGaussians_EXPORT double
TotalVariation(const float *                 x,
               const Dims &                  dims,
               const std::array<double, 3> & spacing,
               double                        eps,
               std::vector<double> *         gradX);

/** PSNR in dB of x against the reference y: 10 log10(range^2 / MSE). */
SpineRegRadiativeGaussians_EXPORT double
PSNR(const float * x, const float * y, size_t n, double range);

} // namespace radgs
} // namespace itk

#endif
