/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkSpineRegDRR_h
#define itkSpineRegDRR_h

#include "SpineRegProjectionExport.h"
#include "itkDRRImageFilterEnums.h"
#include "itkSpineRegTypes.h"
#include "itkTransform.h"
#include "itkXRayViewGeometry.h"

#include <string>
#include <vector>

namespace itk
{
namespace spinereg
{
/** Options of RenderDRR() (and of `spinereg drr`).
 * \ingroup SpineRegProjection */
struct SpineRegProjection_EXPORT DRROptions
{
  /** Siddon (exact radiological path) or Trilinear (fixed step). */
  DRRImageFilterEnums::Method Method{ DRRImageFilterEnums::Method::Siddon };
  /** Trilinear step in mm; 0 = automatic (half the smallest CT spacing); negative throws. */
  double Step{ 0.0 };
  /** Whether Threshold is applied. */
  bool UseThreshold{ false };
  /** HU below this count as mu = 0 (when UseThreshold). */
  double Threshold{ -1000.0 };
  /** Attenuation of water, 1/mm. */
  double MuWater{ 0.02 };
  /** Number of threads; 0 = ITK's default. */
  unsigned int NumberOfThreads{ 0 };
  /** Pull the CT from its pipeline a few slabs at a time (DRRImageFilter::
   * SetStreamInput): for a CT that is the output of a reader that can stream,
   * read once into the attenuation cache with no CT-sized buffer. */
  bool StreamInput{ false };
};

/** Parses "siddon" or "trilinear" (case-insensitive); throws otherwise. */
SpineRegProjection_EXPORT DRRImageFilterEnums::Method
                          DRRMethodFromString(const std::string & name);

/** Renders the DRR of a CT (HU) for one view: pixel = line integral of
 * mu = muWater (1 + HU/1000) (clamped at 0) from the source to the detector
 * pixel centre. `transform` maps world (X-ray) points to CT points (nullptr:
 * identity) and must be linear. Throws an itk::ExceptionObject on bad input
 * (see DRRImageFilter). The result has the view's size and spacing, origin 0
 * and identity direction. */
SpineRegProjection_EXPORT ProjectionImageType::Pointer
                          RenderDRR(const CTImageType *             ct,
                                    const XRayViewGeometry &        view,
                                    const Transform<double, 3, 3> * transform,
                                    const DRROptions &              options = DRROptions());

/** Renders the DRRs of one CT for several views (same transform and options),
 * result k for views[k]. The CT is prepared once (HU to mu, the block grid)
 * and reused: the views are rendered grouped by the memory layout they prefer
 * (DRRImageFilter::GetPreferredMemoryAxis), so the preparation runs at most
 * once per CT axis. Each result equals RenderDRR() of its view bit for bit.
 * Throws like RenderDRR(); an empty list gives an empty result. */
SpineRegProjection_EXPORT std::vector<ProjectionImageType::Pointer>
                          RenderDRRs(const CTImageType *                   ct,
                                     const std::vector<XRayViewGeometry> & views,
                                     const Transform<double, 3, 3> *       transform,
                                     const DRROptions &                    options = DRROptions());
/** The same for a CT of 16-bit integer HU (as a scanner stores it), read
 * without a conversion to float; the DRRs equal those of the same HU in a
 * float CT bit for bit. */
SpineRegProjection_EXPORT std::vector<ProjectionImageType::Pointer>
                          RenderDRRs(const Image<short, 3> *               ct,
                                     const std::vector<XRayViewGeometry> & views,
                                     const Transform<double, 3, 3> *       transform,
                                     const DRROptions &                    options = DRROptions());
} // namespace spinereg
} // namespace itk

#endif
