/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkGradientImageSimilarity_h
#define itkGradientImageSimilarity_h

#include "SpineRegVolumeGradientExport.h"

#include <cstddef>
#include <string>

namespace itk
{
namespace spinereg
{
/** Similarities between a pair of rendered gradient images (Iu, Iv) and the
 * X-ray's gradient images (Xu, Xv), all row-major of nx * ny pixels. Each
 * returns a similarity to MAXIMISE:
 *  - GradientCorrelation: (NCC(Iu, Xu) + NCC(Iv, Xv)) / 2, in [-1, 1];
 *  - GradientDifference (Penney et al. 1998): for each direction,
 *    (1/N) sum A / (A + (X - s I)^2) with A = Var(X) and s the least-squares
 *    scale <X, I> / <I, I>; the mean of both directions, in (0, 1];
 *  - PatternIntensity (Penney et al. 1998), applied to the difference images
 *    D = X - s I of each direction (so it too works on gradients):
 *    (1/(N K)) sum_p sum_{|q-p| <= r} sigma^2 / (sigma^2 + (D(p) - D(q))^2),
 *    r = 3 pixels (K neighbours), sigma = PatternIntensitySigmaFactor * std(X).
 * A rendered image with zero variance (the CT projects off the detector) gives
 * the worst value (0 for GC, and the value of s = 0 for the others). */
enum class GradientSimilarityEnum
{
  GradientCorrelation,
  GradientDifference,
  PatternIntensity
};

/** "gc", "gd", "pi" (also the long names); throws on anything else. */
SpineRegVolumeGradient_EXPORT GradientSimilarityEnum
                              GradientSimilarityFromString(const std::string & name);
SpineRegVolumeGradient_EXPORT std::string
                              GradientSimilarityToString(GradientSimilarityEnum s);

/** \param type which similarity.
 * \param iu, iv rendered gradient images; \param xu, xv X-ray gradient images.
 * \param nx, ny image size. \param sigmaFactor pattern-intensity sigma / std(X). */
SpineRegVolumeGradient_EXPORT double
ComputeGradientSimilarity(GradientSimilarityEnum type,
                          const float *          iu,
                          const float *          iv,
                          const float *          xu,
                          const float *          xv,
                          unsigned int           nx,
                          unsigned int           ny,
                          double                 sigmaFactor = 0.5);

/** Normalised cross-correlation of two arrays; 0 when either has zero variance. */
SpineRegVolumeGradient_EXPORT double
NormalizedCrossCorrelation(const float * a, const float * b, std::size_t n);

} // namespace spinereg
} // namespace itk

#endif
