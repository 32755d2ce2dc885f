/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkSpineRegUltrasoundRegistration_h
#define itkSpineRegUltrasoundRegistration_h

#include "SpineRegUltrasoundExport.h"
#include "itkSpineRegProgress.h"
#include "itkSpineRegTypes.h"
#include "itkPatchLC2.h"
#include "itkUltrasoundSimulationKernel.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <string>
#include <utility>
#include <vector>

namespace itk
{
namespace spinereg
{
/** The value of a per-level setting list (e.g. EvaluationsPerLevel,
 * MeasurePerLevel) at `level`: the last value repeats; `fallback` for an
 * empty list. */
template <typename T, typename TFallback>
T
ValueForLevel(const std::vector<T> & list, size_t level, TFallback fallback)
{
  return list.empty() ? static_cast<T>(fallback) : list[std::min(level, list.size() - 1)];
}

/** Settings of RegisterUltrasoundRigid.
 * \ingroup SpineRegUltrasound */
struct SpineRegUltrasound_EXPORT UltrasoundRigidRegistrationOptions
{
  /** Evaluation-grid shrink factors, coarse to fine (multi-resolution). */
  std::vector<unsigned int> ShrinkFactors{ 4, 2 };
  /** Maximum (1+1)-ES iterations per level (last value repeats if shorter). */
  std::vector<unsigned int> IterationsPerLevel{ 300, 200 };
  /** Initial search radii of the first level (mm, rad); later levels start at
   * LevelRadiusFactor times these. CMA-ES: sigma of the first level. A wide
   * first level (8 mm / 8 deg with a population of 24) is what captures
   * +-10 mm / +-10 deg starts; a narrower one ends in a false optimum from
   * some of them (docs/results/phantom.md). */
  double InitialTranslationRadius{ 8.0 };
  double InitialRotationRadius{ 0.14 };
  double LevelRadiusFactor{ 0.2 };
  /** Optimiser: CMA-ES (SpineRegOptimizers; the default, a global search
   * that captures more starts) or ITK's (1+1)-ES (a local search). */
  enum class OptimizerType
  {
    CMAES,
    OnePlusOne
  };
  OptimizerType Optimizer{ OptimizerType::CMAES };
  /** Maximum metric evaluations per level (CMA-ES). */
  std::vector<unsigned int> EvaluationsPerLevel{ 1000, 300 };
  /** CMA-ES bounds: the search stays within these of the initial pose (mm, rad). */
  double SearchRangeMM{ 25.0 };
  double SearchRangeRadians{ 0.44 };
  /** Poses whose overlap with the CT is below this fraction of the field of
   * view are rejected (LC2Metric::MinimumOverlapFraction). */
  double MinimumOverlapFraction{ 0.5 };
  /** CMA-ES population size per level (0 = 4 + 3 ln 6 = 9; last value repeats). */
  std::vector<unsigned int> PopulationPerLevel{ 24, 0 };
  /** CMA-ES: independent runs of the first level from the start pose (seeds
   * differ; run 0 is the single run of FirstLevelRuns = 1), the best kept:
   * the failures of one run end in a false optimum that another run from the
   * same start usually escapes; two runs were as good as three for less time
   * (docs/results/phantom.md). */
  unsigned int FirstLevelRuns{ 2 };
  /** CMA-ES IPOP restarts per level. */
  unsigned int NumberOfRestarts{ 0 };
  /** Wrong-level check (needs labels with at least two vertebrae). Vertebrae
   * look alike, so a search from a start far along the spine can lock onto
   * the neighbouring level (a few starts in a hundred, one vertebra off).
   * After the last level, the first level runs again
   * (one run, its own seed) from the result moved by one vertebra along the
   * spine, up and down (the mean step between the centroids of adjacent
   * vertebrae, in CT space; label values count vertebrae, VerSe's
   * convention). A candidate that ends on another level (its
   * pose moves the labelled spine's centre by at least half a step along the
   * spine) with a lower first-level -LC2 than the registration's own first
   * level goes through the remaining levels, and replaces the result if its
   * finest-level -LC2 is lower too. Otherwise the result is the
   * registration's own, unchanged. Costs two first-level runs (more only
   * when a candidate wins the first level). */
  bool CheckNeighbouringLevels{ true };
  /** The wrong-level check's first-level search budget per candidate
   * (metric evaluations; 0 = the first level's EvaluationsPerLevel). */
  unsigned int NeighbouringLevelEvaluations{ 600 };
  /** Stop a level when the search step falls below this (mm; rotations
   * measured as InitialTranslationRadius/InitialRotationRadius mm per rad). */
  double Epsilon{ 0.02 };
  /** Seed of the optimiser's random generator (results are reproducible). */
  unsigned int Seed{ 1 };
  /** Called after each optimiser iteration with the stage, the evaluations,
   * the best value and the time so far (RegistrationProgressReporter turns it
   * into ITK ProgressEvents); empty for none. */
  RegistrationProgressCallback Progress;
  /** Probe: a curvilinear fan if set; otherwise the linear beam direction argument is used. */
  bool                    UseProbeGeometry{ false };
  UltrasoundProbeGeometry Probe;
  /** Optional ultrasound field-of-view mask (on the ultrasound grid). */
  const UltrasoundMaskImageType * Mask{ nullptr };
  /** Without a Mask: treat the ultrasound's zero voxels as outside the field
   * of view (the convention of scanner exports and of the phantom's us.nii.gz,
   * whose field of view is 1..255). Without any mask, the air above the skin
   * and the blank borders of a freehand sweep would enter the fit and the skin
   * would be simulated as a fully reflecting (bone) interface. */
  bool FieldOfViewFromNonZero{ true };
  /** Optimise rotations about the field of view's centroid (the result is
   * still expressed about the spine's centroid, see the result's Transform). */
  bool RotateAboutFieldOfView{ true };
  /** Sample a crop of the CT: the field of view's bounding box seen through the
   * initial pose, padded by this (mm); 0 = the whole CT. */
  double CropMarginMM{ 40.0 };
  /** Coupling gel: the air around the body in the sampled CT (the crop, when
   * CropMarginMM > 0) becomes CouplingGelHU (ReplaceOutsideAirWithCouplingGel
   * with AirThresholdHU). The probe couples through gel, so an ultrasound shows
   * no air above the skin; left as air, the skin-air step is a total reflector
   * wherever it falls inside the dilated field of view and occludes whole scan
   * lines, and LC2 peaks off the truth (docs/results/phantom.md). */
  bool   CouplingGel{ true };
  double AirThresholdHU{ -500.0 };
  double CouplingGelHU{ 0.0 };
  /** Coarse levels (shrink s > 1) sample the CT smoothed by a Gaussian of
   * sigma = CoarseSmoothingFactor (s - 1) times the ultrasound spacing (mm);
   * 0 = no smoothing. */
  double CoarseSmoothingFactor{ 0.5 };
  /** Coarse levels sample the smoothed (cropped) CT averaged over blocks
   * (ShrinkCTByAveraging) of about half their grid spacing: 8 times fewer
   * voxels to sample and a faster coarse level, but a narrower capture than
   * the full-resolution crop (docs/results/phantom.md): off by default. */
  bool ShrinkCTForCoarseLevels{ false };
  /** LC2Metric::FitBoneInterfaceValue: bone-interface voxels take the fitted
   * mean of U over them instead of max U. */
  bool FitBoneInterfaceValue{ true };
  /** The similarity of each level (the last value repeats). */
  enum class MeasureType
  {
    /** Gill 2009: the global LC2 of the ultrasound simulated from the CT
     * (reflection, occlusion, mapped CT; one fit over the field of view). */
    Simulation,
    /** The simulation's LC2 fitted patch by patch (LC2Metric::UsePatchLC2). */
    SimulationPatches,
    /** Wein 2008 / 2013, Fuerst 2014: patch-wise LC2 of the CT's intensity and
     * gradient magnitude, no simulation (LC2Metric::UseIntensityGradientPatchLC2). */
    IntensityGradientPatches,
    /** As IntensityGradientPatches with a third feature, the CT's gradient
     * along the beam where HU rises along it (the surfaces that face the
     * probe, where an ultrasound shows bone). */
    IntensityGradientBeamPatches
  };
  /** Default: intensity-gradient patches with the beam feature on every
   * level, 8 mm half-width on the coarse level (capture), 5 mm on the fine
   * one (accuracy). On ultrasound made by independent software the patches
   * peak at the truth where the simulation's global LC2 does not, and the
   * beam feature tells the surface facing the probe from the one behind the
   * bone (docs/ultrasound.md). */
  std::vector<MeasureType> MeasurePerLevel{ MeasureType::IntensityGradientBeamPatches };
  /** Patch half-width (mm) per level (the last value repeats); a patch has
   * (2r+1)^3 evaluation voxels with r = this over the level's grid spacing,
   * rounded, at least 1. Used by the patch measures. */
  std::vector<double> PatchHalfWidthMM{ 8.0, 5.0 };
  /** Simulation constants (tau, a, mapped CT). */
  UltrasoundSimulationParameters Simulation;
  /** Threads per evaluation (0 = default). */
  unsigned int MaximumNumberOfThreads{ 0 };
};

/** What RegisterUltrasoundRigid returns. Metric values are -LC2 (minimised)
 * on the finest level's evaluation grid. */
struct SpineRegUltrasound_EXPORT UltrasoundRigidRegistrationResult
{
  /** Ultrasound world -> CT (p_ct = T(p_us)); centre = centroid of the labelled
   * spine mapped to the ultrasound world by the initial pose (or the
   * ultrasound volume centre without labels). */
  RigidTransformType::Pointer Transform;
  double                      MetricInitial{ 0.0 };
  double                      MetricFinal{ 0.0 };
  SizeValueType               Evaluations{ 0 };
  double                      Seconds{ 0.0 };
  bool                        Converged{ false };
  std::string                 StopReason;
  /** CheckNeighbouringLevels: the level of the result relative to the
   * registration's own (in vertebrae, + toward higher labels) when a
   * neighbouring level's candidate was taken; 0 otherwise. */
  int LevelShift{ 0 };
  /** Convergence: after each optimiser iteration / CMA-ES generation, the number of
   * metric evaluations used so far and the best value so far of the optimised
   * measure (-LC2, lower is better, as the optimiser sees it). Non-increasing
   * within a level. Levels follow each other in order, evaluations cumulative;
   * each level starts with one entry for its start pose (the previous level's
   * result, evaluated once on this level's grid, an evaluation counted in
   * Evaluations), since -LC2 on different grids is not comparable. With
   * CheckNeighbouringLevels, one more entry after the check's evaluations.
   * The last entry is MetricFinal. */
  std::vector<std::pair<SizeValueType, double>> History;
  /** Index into History of each level's first entry (one per ShrinkFactors entry). */
  std::vector<size_t> HistoryLevelStarts;
};

/** The CT as an ultrasound probe sees it through coupling gel: every voxel
 * below airThresholdHU that is connected (6-neighbourhood, through such
 * voxels) to a face of the CT's grid is set to gelHU; air inside the body
 * (bowel gas, lungs) is kept. Returns a new image on the CT's grid.
 * \param ct CT in HU (fully buffered)
 * \param airThresholdHU voxels below this are air
 * \param gelHU the HU given to the outside air
 * \param replaced receives the number of voxels replaced (or null)
 * Throws an ExceptionObject for a null or unusable CT or non-finite values. */
SpineRegUltrasound_EXPORT CTImageType::Pointer
                          ReplaceOutsideAirWithCouplingGel(const CTImageType * ct,
                                                           double              airThresholdHU = -500.0,
                                                           double              gelHU = 0.0,
                                                           SizeValueType *     replaced = nullptr);

/** Sets a level's similarity on an LC2 metric (LC2Metric, GroupwiseLC2Metric:
 * any class with their patch setters): the measure, its gradient features and
 * the patch radius r = halfWidthMM / gridSpacingMM, rounded, at least 1.
 * \param metric the metric \param measure the level's measure
 * \param halfWidthMM patch half-width \param gridSpacingMM the level's evaluation-grid spacing
 * \param echoDepthMM the intensity-gradient patches' bone-echo depth (0: none; SetPatchEchoDepth) */
template <typename TMetric>
void
SetUltrasoundMeasure(TMetric *                                       metric,
                     UltrasoundRigidRegistrationOptions::MeasureType measure,
                     double                                          halfWidthMM,
                     double                                          gridSpacingMM,
                     double                                          echoDepthMM = 0.0)
{
  using Measure = UltrasoundRigidRegistrationOptions::MeasureType;
  metric->SetPatchRadius(std::max(1u, static_cast<unsigned>(std::lround(halfWidthMM / gridSpacingMM))));
  metric->SetUsePatchLC2(measure == Measure::SimulationPatches);
  metric->SetUseIntensityGradientPatchLC2(measure == Measure::IntensityGradientPatches ||
                                          measure == Measure::IntensityGradientBeamPatches);
  metric->SetPatchGradientFeatures(measure == Measure::IntensityGradientBeamPatches
                                     ? IntensityGradientPatchLC2::GradientFeatures::MagnitudeAndBeam
                                     : IntensityGradientPatchLC2::GradientFeatures::Magnitude);
  metric->SetPatchEchoDepth(echoDepthMM);
}

/** The field of view of an ultrasound volume: 1 where the intensity is
 * non-zero (and finite), 0 elsewhere; same grid. Throws if no voxel is non-zero.
 * \param us ultrasound volume
 * \ingroup SpineRegUltrasound */
SpineRegUltrasound_EXPORT UltrasoundMaskImageType::Pointer
                          MakeUltrasoundFieldOfViewMask(const UltrasoundImageType * us);

/** The centroid (world) of the field of view: the mask's voxels (all voxels
 * without a mask). Throws if the mask is empty.
 * \param us ultrasound volume (its grid)
 * \param mask field of view on the ultrasound grid, or null
 * \ingroup SpineRegUltrasound */
SpineRegUltrasound_EXPORT Point<double, 3>
ComputeFieldOfViewCentroid(const UltrasoundImageType * us, const UltrasoundMaskImageType * mask);

/** A copy of the part of the CT that the field of view can reach: the
 * bounding box of the field of view (ultrasound index space) mapped through
 * `transform` (ultrasound world -> CT), padded by marginMM along every axis,
 * clipped to the CT (at least 2 voxels per axis). Same spacing and direction;
 * origin moved so that geometry is preserved.
 * \param ct CT in HU
 * \param us ultrasound volume (its grid)
 * \param mask field of view, or null (the whole grid)
 * \param transform ultrasound world -> CT
 * \param marginMM padding (mm)
 * \ingroup SpineRegUltrasound */
SpineRegUltrasound_EXPORT CTImageType::Pointer
                          CropCTToUltrasound(const CTImageType *             ct,
                                             const UltrasoundImageType *     us,
                                             const UltrasoundMaskImageType * mask,
                                             const Transform<double, 3, 3> * transform,
                                             double                          marginMM);

/** A CT averaged over blocks of f[0] x f[1] x f[2] voxels (the last, partial
 * block of an axis averages what is there): spacing times f, same direction,
 * each output voxel at the physical centre of its block. Coarse registration
 * levels sample this smaller image (fewer cache misses, cheaper smoothing).
 * \param ct CT (fully buffered)
 * \param factors block size per axis (>= 1; all 1 gives a copy)
 * \ingroup SpineRegUltrasound */
SpineRegUltrasound_EXPORT CTImageType::Pointer
                          ShrinkCTByAveraging(const CTImageType * ct, const std::array<unsigned int, 3> & factors);

/** Rigid ultrasound-to-CT registration with LC2 (Gill 2009) over the 6
 * Euler parameters, coarse evaluation grid first, each level starting from the
 * previous one's best pose with a smaller step. Optimiser: ITK's (1+1)-ES
 * (seeded, scaled mm vs rad) or CMA-ES (CMAEvolutionStrategyOptimizerv4,
 * bounded around the initial pose, each generation evaluated on a thread pool
 * holding one single-threaded LC2Metric clone per thread).
 * \param ct CT in HU
 * \param us ultrasound volume
 * \param beamDirection linear probe's beam direction in ultrasound world space (ignored if options.UseProbeGeometry)
 * \param labels optional vertebra labels on the CT grid (for the rotation centre); may be null
 * \param init optional initial pose (ultrasound world -> CT); null = identity
 * \param options see UltrasoundRigidRegistrationOptions
 * Throws an ExceptionObject on bad input (see LC2Metric::Initialize). */
SpineRegUltrasound_EXPORT UltrasoundRigidRegistrationResult
RegisterUltrasoundRigid(const CTImageType *                        ct,
                        const UltrasoundImageType *                us,
                        const Vector<double, 3> &                  beamDirection,
                        const LabelImageType *                     labels,
                        const RigidTransformType *                 init,
                        const UltrasoundRigidRegistrationOptions & options = UltrasoundRigidRegistrationOptions());

} // namespace spinereg
} // namespace itk

#endif
