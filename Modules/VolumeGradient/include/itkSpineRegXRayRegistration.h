/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkSpineRegXRayRegistration_h
#define itkSpineRegXRayRegistration_h

#include "SpineRegVolumeGradientExport.h"
#include "itkGradientImageSimilarity.h"
#include "itkSpineRegTypes.h"
#include "itkXRayViewGeometry.h"

#include <string>
#include <vector>

namespace itk
{
namespace spinereg
{
/** Methods of `spinereg register-xray --method`. */
enum class XRayRegistrationMethodEnum
{
  VRT,
  VGR,
  VGC,
  NormalizedVGC
};
/** "vrt", "vgr", "vgc", "nvgc"; throws on anything else. */
SpineRegVolumeGradient_EXPORT XRayRegistrationMethodEnum
                              XRayRegistrationMethodFromString(const std::string & name);
SpineRegVolumeGradient_EXPORT std::string
                              XRayRegistrationMethodToString(XRayRegistrationMethodEnum m);

/** Optimisers of `--optimizer` this module provides. */
enum class XRayOptimizerEnum
{
  BestNeighbor,
  Powell
};
/** "best-neighbor" (or "best-neighbour"), "powell"; throws on anything else
 * (CMA-ES lives in the Optimizers module). */
SpineRegVolumeGradient_EXPORT XRayOptimizerEnum
XRayOptimizerFromString(const std::string & name);

/** Settings of RegisterXRay(); the defaults are what the tests and the
 * evaluation use. */
struct XRayRegistrationOptions
{
  /** HU window before the attenuation conversion (a bone window: soft
   * tissue, fat, skin and air fall below it and are not registered; the
   * attenuation is taken relative to the window's lower end). */
  double WindowMinimumHU{ 150.0 };
  double WindowMaximumHU{ 1500.0 };
  /** mu_water (1/mm). */
  double MuWater{ 0.02 };
  /** Fraction of the eligible voxels kept as significant. */
  double SignificantVoxelFraction{ 0.05 };
  /** Mask dilation (voxels) around the chosen vertebra. */
  unsigned int MaskDilationRadius{ 2 };
  /** Similarity for VRT, VGR and NVGC. */
  GradientSimilarityEnum Similarity{ GradientSimilarityEnum::GradientCorrelation };
  /** Ray step (mm) for VRT and VGR; 0 = CT's smallest spacing. */
  double StepLengthMM{ 0.0 };
  /** Coarse-to-fine: one stage per entry, each the X-ray smoothing sigma in
   * mm on the detector; the rendered modes compare on a detector shrunk so
   * that its pixel is at most CoarsePixelMM (first stage) / FinePixelMM. */
  std::vector<double> SmoothingSigmaMM{ 2.0, 0.75 };
  double              CoarsePixelMM{ 4.0 };
  double              FinePixelMM{ 2.0 };
  /** Initial best-neighbour step per stage (1 = 1 mm / 1 degree). */
  std::vector<double> InitialStep{ 4.0, 1.0 };
  /** Final step (1 = 1 mm / 1 degree). */
  double MinimumStep{ 0.05 };
  /** Evaluation budget over all stages. */
  unsigned int MaximumEvaluations{ 4000 };
  /** Threads (0 = ITK's default). */
  unsigned int NumberOfThreads{ 0 };
};

/** What RegisterXRay() reports (the `--report` JSON fields). */
struct XRayRegistrationResult
{
  /** World-to-CT pose, centre = centroid of the registered region in world space. */
  RigidTransformType::Pointer Transform;
  double                      MetricInitial{ 0.0 };
  double                      MetricFinal{ 0.0 };
  SizeValueType               Evaluations{ 0 };
  double                      Seconds{ 0.0 };
  bool                        Converged{ false };
  std::string                 StopReason;
  SizeValueType               NumberOfSignificantVoxels{ 0 };
  /** Seconds spent building the gradient volume (included in Seconds). */
  double PreprocessingSeconds{ 0.0 };
};

/** Rigid 2D/3D registration of a CT (or one labelled vertebra) to one or more
 * X-ray views by the volume-gradient methods.
 * \param ct CT in HU. \param labels label map on the CT grid, or null.
 * \param level label to register (0 = every non-zero label; ignored without labels).
 * \param xrays one image per view (line integrals or raw, as the view says).
 * \param views the views (same count as xrays).
 * \param method VRT, VGR, VGC or NormalizedVGC. \param optimizer the search.
 * \param init initial world-to-CT pose (null = identity).
 * \param options the settings above.
 * Throws an itk::ExceptionObject on bad input (see the metric and filter). */
SpineRegVolumeGradient_EXPORT XRayRegistrationResult
RegisterXRay(const CTImageType *                                    ct,
             const LabelImageType *                                 labels,
             int                                                    level,
             const std::vector<ProjectionImageType::ConstPointer> & xrays,
             const std::vector<XRayViewGeometry> &                  views,
             XRayRegistrationMethodEnum                             method,
             XRayOptimizerEnum                                      optimizer,
             const RigidTransformType *                             init,
             const XRayRegistrationOptions &                        options = XRayRegistrationOptions());

/** The report as JSON text (the fields of cli-contract.md plus extras). */
SpineRegVolumeGradient_EXPORT std::string
XRayRegistrationResultToJSON(const XRayRegistrationResult & result, XRayRegistrationMethodEnum method);

} // namespace spinereg
} // namespace itk

#endif
