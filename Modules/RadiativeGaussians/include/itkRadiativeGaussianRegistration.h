/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkRadiativeGaussianRegistration_h
#define itkRadiativeGaussianRegistration_h

#include "SpineRegRadiativeGaussiansExport.h"
#include "itkRadiativeGaussianPredictor.h"
#include "itkRadiativeGaussianPriorFit.h"
#include "itkRadiativeGaussianSet.h"
#include "itkSpineRegTypes.h"
#include "itkXRayViewGeometry.h"

#include <string>
#include <vector>

namespace itk
{
namespace spinereg
{
/** Options of RegisterVolumes3D() (ITK v4 rigid 3D/3D registration). */
struct Rigid3DRegistrationOptions
{
  /** "correlation" (CorrelationImageToImageMetricv4) or "mattes" (Mattes MI, 32 bins). */
  std::string Metric{ "correlation" };
  /** Iterations per level of RegularStepGradientDescentOptimizerv4. */
  unsigned int Iterations{ 60 };
  /** Initial step (in units of the physical-shift scales, about mm) and the minimum step. */
  double LearningRate{ 1.0 };
  double MinimumStepLength{ 1e-3 };
  /** Pyramid: shrink factors and smoothing sigmas (mm) per level. One level by
   * default: the reconstruction's own stage-1 pose is the start, within a few
   * mm, and a second, smoothed level cost more than it gained on the phantom. */
  std::vector<unsigned int> ShrinkFactors{ 1 };
  std::vector<double>       SmoothingSigmasMM{ 0.0 };
  /** Fraction of the fixed voxels sampled by the metric (regular grid, fixed seed); 1 = all. */
  double SamplingPercentage{ 0.2 };
  /** Called after each iteration (stage, renders or evaluations, best loss,
   * time); empty for none. RegisterGaussian() sets it from its own Progress. */
  spinereg::RegistrationProgressCallback Progress;
};

/** What RegisterVolumes3D() returns. */
struct Rigid3DRegistrationResult
{
  /** Fixed-to-moving (world-to-CT) Euler3D transform. */
  RigidTransformType::Pointer Transform;
  /** The optimised v4 metric (on its sampled points, lower is better) at the
   * start pose and at the result. */
  double       MetricInitial{ 0.0 };
  double       MetricFinal{ 0.0 };
  unsigned int Iterations{ 0 };
  /** Metric evaluations: one per iteration, plus the evaluation at the final
   * pose and, where the last step went uphill, the one at the best pose
   * returned instead (the History's last count, less its offset). */
  unsigned int Evaluations{ 0 };
  bool         Converged{ false };
  std::string  StopReason;
  /** Convergence: after each optimiser iteration, the number of metric
   * evaluations used so far (cumulative over the levels, plus
   * HistoryEvaluationOffset) and the best value so far of the optimised
   * metric (lower is better). The pyramid levels differ in measure (their
   * smoothing): HistoryLevelStarts holds the index of each level's first
   * entry, and the best value restarts there; non-increasing within a level.
   * The last entry is the evaluation at the returned pose: its value is
   * MetricFinal (the returned pose is the best one of the last level). */
  std::vector<std::pair<SizeValueType, double>> History;
  std::vector<size_t>                           HistoryLevelStarts;
};

/** Rigid 3D/3D registration with ITK's v4 framework (Euler3DTransform,
 * correlation or Mattes MI, multi-resolution): finds T with fixed(x) ~ moving(T(x)).
 * Returns the best pose the last level visited (the regular-step descent's
 * last step may go uphill).
 * \param fixed the reconstruction (world).
 * \param moving the CT vertebra's attenuation.
 * \param initial world-to-CT start (null = identity); its centre is replaced by the fixed image's centroid.
 * \param options optimiser, metric and pyramid settings.
 * \param historyEvaluationOffset added to the evaluation counts of the result's History (the
 *        evaluations spent before this registration, e.g. by a reconstruction). */
SpineRegRadiativeGaussians_EXPORT Rigid3DRegistrationResult
RegisterVolumes3D(const DensityImageType *           fixed,
                  const DensityImageType *           moving,
                  const RigidTransformType *         initial,
                  const Rigid3DRegistrationOptions & options = Rigid3DRegistrationOptions(),
                  SizeValueType                      historyEvaluationOffset = 0);

/** Options of RegisterGaussian(). */
struct GaussianRegistrationOptions
{
  /** X-rays show a bone against soft tissue, so this route fits (and
   * registers) the attenuation in excess of water: PriorFit.BackgroundHU = 0. */
  GaussianRegistrationOptions() { PriorFit.BackgroundHU = 0.0; }
  /** The prior: used as is when not empty (in CT coordinates), else fitted with PriorFit. */
  RadiativeGaussianSet Prior;
  /** The CT vertebra's attenuation the reconstruction is registered to (CT
   * grid, cropped; see PrepareGaussianVertebra()): used as is when set, else
   * computed from the CT and labels. Like the prior it is preoperative, a
   * property of the CT vertebra: compute both once and reuse them. */
  DensityImageType::ConstPointer Target;
  RadiativeGaussianPriorOptions  PriorFit;
  PriorRefinementOptions         Reconstruction;
  Rigid3DRegistrationOptions     Registration;
  /** Voxel size of the voxelized reconstruction (mm; axis-aligned world grid). */
  double ReconstructionSpacing{ 2.0 };
  /** A CT coarser than this (mm) along an axis is resampled there to this
   * spacing (ResampleCoarseCT, around the vertebra) before the prior's fit
   * and the 3D/3D target: on a 3 mm CT the route ended 2-5 mm (mTRE) from
   * the truth. 0: the CT's own grid. */
  double MaximumCTSpacingMM{ 1.5 };
  /** Start the 3D/3D registration from the reconstruction's rigid estimate
   * (true) or from the user's initial transform (false). */
  bool InitializeFromReconstruction{ true };
  /** Called after each iteration of the reconstruction and of the 3D/3D
   * registration (stage "reconstruction ..." / "3D/3D"); empty for none. */
  spinereg::RegistrationProgressCallback Progress;
};

/** What RegisterGaussian() returns (the fields of the CLI's --report). */
struct GaussianRegistrationResult
{
  /** World-to-CT transform (p_ct = T(p_world)), centre = the vertebra's centroid in the world. */
  RigidTransformType::Pointer Transform;
  /** World-to-CT transform estimated by the reconstruction's rigid stage (the 3D/3D start). */
  RigidTransformType::Pointer ReconstructionTransform;
  /** The voxelized reconstruction (world grid). */
  DensityImageType::Pointer Reconstruction;
  /** The reconstructed Gaussians (world). */
  RadiativeGaussianSet Gaussians;
  /** 3D/3D metric before and after (the v4 metric's value, lower is better). */
  double MetricInitial{ 0.0 };
  double MetricFinal{ 0.0 };
  /** Projector renders + 3D/3D metric evaluations (Rigid3DRegistrationResult::Evaluations). */
  unsigned int Evaluations{ 0 };
  /** Reconstruction + registration wall time (the prior fit is preoperative and excluded). */
  double      Seconds{ 0.0 };
  bool        Converged{ false };
  std::string StopReason;
  double      PriorSeconds{ 0.0 };
  double      ReconstructionSeconds{ 0.0 };
  double      RegistrationSeconds{ 0.0 };
  /** Process CPU time (all threads) of the reconstruction and of the registration. */
  double       ReconstructionCPUSeconds{ 0.0 };
  double       RegistrationCPUSeconds{ 0.0 };
  double       PriorPSNR{ 0.0 };
  double       PriorSSIM{ 0.0 };
  unsigned int NumberOfGaussians{ 0 };
  /** Stage-1 loss (mean 1 - NCC over views) before and after, and the final projection SSIM. */
  double PoseLossInitial{ 0.0 };
  double PoseLossFinal{ 0.0 };
  double ProjectionSSIM{ 0.0 };
  /** Convergence of the 3D/3D registration (the final measure of the route):
   * after each optimiser iteration, the number of evaluations used so far by
   * the whole route (the reconstruction's projector renders first, then the
   * 3D/3D metric evaluations) and the best value so far of the 3D/3D metric
   * (lower is better). Non-increasing within a pyramid level (HistoryLevelStarts:
   * index of each level's first entry; one level by default); ends at MetricFinal. */
  std::vector<std::pair<SizeValueType, double>> History;
  std::vector<size_t>                           HistoryLevelStarts;
  /** Convergence of the reconstruction (PriorRefinementGaussianPredictor):
   * after each iteration, the projector renders so far and the best value so
   * far of its loss. Levels, each with its own measure (and restarting best
   * value): per round of stage 1 (PoseRounds) the blurred set on the coarse
   * detector, then the prior on the fine detector (1 - the pose similarity),
   * and last stage 2 (L1 + D-SSIM + TV + prior pull);
   * ReconstructionHistoryLevelStarts holds the index of each level's first
   * entry. Non-increasing within a level. */
  std::vector<std::pair<SizeValueType, double>> ReconstructionHistory;
  std::vector<size_t>                           ReconstructionHistoryLevelStarts;
};

/** The preoperative part of the route for one vertebra: the CT vertebra's
 * attenuation (the 3D/3D target) and the fitted prior. */
struct GaussianVertebraPreparation
{
  /** The prior (CT coordinates). */
  RadiativeGaussianSet Prior;
  /** The 3D/3D target: ComputeVertebraAttenuation(ct, labels, level, muWater, TargetMarginMM, backgroundHU). */
  DensityImageType::Pointer Target;
  /** Fit quality on the vertebra's attenuation (PriorFit.MarginMM crop) and the fit's wall time. */
  double PriorPSNR{ 0.0 };
  double PriorSSIM{ 0.0 };
  double Seconds{ 0.0 };
  /** True when the prior was read from a cache file rather than fitted. */
  bool PriorFromFile{ false };
};

/** Margin (mm) of the CT crop that RegisterGaussian() registers to. */
constexpr double GaussianRegistrationTargetMarginMM = 6.0;

/** Fits the prior of a vertebra and computes its 3D/3D target with the
 * options' PriorFit settings (options.Prior, when not empty, is taken
 * instead of a fit). Put the result in options.Prior and options.Target to
 * run RegisterGaussian() many times on the same CT (the evaluation's trials). */
SpineRegRadiativeGaussians_EXPORT GaussianVertebraPreparation
PrepareGaussianVertebra(const CTImageType *                 ct,
                        const LabelImageType *              labels,
                        int                                 level,
                        const GaussianRegistrationOptions & options = GaussianRegistrationOptions());

/** The same with the prior cached in a file (the RadiativeGaussianSet text
 * format): when priorFile exists it is read (and must lie on the vertebra:
 * its centroid within 10 mm of the label's, else an exception), otherwise the
 * prior is fitted and written there atomically. An empty name never caches. */
SpineRegRadiativeGaussians_EXPORT GaussianVertebraPreparation
PrepareGaussianVertebra(const CTImageType *                 ct,
                        const LabelImageType *              labels,
                        int                                 level,
                        const GaussianRegistrationOptions & options,
                        const std::string &                 priorFile);

/** The RadGS-Reg route for one vertebra: fit (or take) the prior, reconstruct
 * it from the X-rays with PriorRefinementGaussianPredictor starting at `init`,
 * voxelize, and register the reconstruction to the CT vertebra 3D/3D.
 * Throws on bad input (NaN, label map not matching the CT, empty label, an
 * X-ray of the wrong size, a view that misses the vertebra).
 * \param ct CT in HU.  \param labels its label map.  \param level the vertebra's label.
 * \param xrays line-integral (or raw, per view) images.  \param views their geometries.
 * \param init world-to-CT start (null = identity). */
SpineRegRadiativeGaussians_EXPORT GaussianRegistrationResult
RegisterGaussian(const CTImageType *                                    ct,
                 const LabelImageType *                                 labels,
                 int                                                    level,
                 const std::vector<ProjectionImageType::ConstPointer> & xrays,
                 const std::vector<XRayViewGeometry> &                  views,
                 const RigidTransformType *                             init,
                 const GaussianRegistrationOptions &                    options = GaussianRegistrationOptions());

/** Reconstruction quality against the truth vertebra: SSIM and PSNR (ComputeImageSSIM / PSNR). */
struct ReconstructionQuality
{
  double SSIM{ 0.0 };
  double PSNR{ 0.0 };
};

/** Maps a reconstruction (world grid) into the CT by the true world-to-CT
 * transform (linear interpolation, 0 outside) on the truth vertebra's grid and
 * scores it against the truth vertebra (e.g. ComputeVertebraAttenuation with
 * the route's BackgroundHU).
 * \param reconstruction voxelized reconstruction in the world.
 * \param truth true world-to-CT transform. \param truthVertebra the reference. */
SpineRegRadiativeGaussians_EXPORT ReconstructionQuality
ComputeReconstructionQuality(const DensityImageType *   reconstruction,
                             const RigidTransformType * truth,
                             const DensityImageType *   truthVertebra);

/** Voxelizes a set on an axis-aligned world grid covering its k-sigma box. */
SpineRegRadiativeGaussians_EXPORT DensityImageType::Pointer
VoxelizeOnBoundingGrid(const RadiativeGaussianSet & set, double spacing, double k = 3.0);

} // namespace spinereg
} // namespace itk

#endif
