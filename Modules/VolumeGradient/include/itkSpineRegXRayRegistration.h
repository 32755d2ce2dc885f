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
#include "itkGradientVolume.h"
#include "itkSpineRegProgress.h"
#include "itkSpineRegTypes.h"
#include "itkXRayViewGeometry.h"

#include <string>
#include <utility>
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
  Powell,
  CMAES
};
/** "best-neighbor" (or "best-neighbour"), "powell", "cmaes"; throws on anything else. */
SpineRegVolumeGradient_EXPORT XRayOptimizerEnum
                              XRayOptimizerFromString(const std::string & name);
SpineRegVolumeGradient_EXPORT std::string
                              XRayOptimizerToString(XRayOptimizerEnum o);

class MPIContext;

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
  /** Fraction of the eligible voxels (inside the dilated label mask, or the
   * whole CT) kept as significant, the largest gradients first. Large enough
   * to keep the weaker inner cortical edges beside the outer ones, which the
   * X-ray also shows; too few voxels bias the optimum (docs/xray.md,
   * Testing/VolumeGradient/spinereg_vg_bias). */
  double SignificantVoxelFraction{ 0.15 };
  /** VGC and NVGC, every stage but the last (the coarse ones): only the
   * strongest voxels, this fraction of the eligible ones (at most
   * SignificantVoxelFraction). The outer cortical edges alone give the wider
   * capture range; the last stage uses every significant voxel for an unbiased
   * optimum. */
  double CoarseSignificantVoxelFraction{ 0.05 };
  /** Mask dilation (voxels) around the chosen vertebra. */
  unsigned int MaskDilationRadius{ 2 };
  /** A CT coarser than this (mm) along any axis is resampled (trilinear; the
   * label map by nearest neighbour) to this spacing along those axes, over
   * the registered region's box, before its gradient: a thick-slice CT
   * otherwise gives too few significant voxels, placed on its coarse grid,
   * and the splatting methods' optimum moves off. 0: the CT's own grid. */
  double MaximumCTSpacingMM{ 1.5 };
  /** Similarity for VRT, VGR and NVGC. */
  GradientSimilarityEnum Similarity{ GradientSimilarityEnum::GradientCorrelation };
  /** Ray step (mm) for VRT and VGR; 0 = CT's smallest spacing (VGR's last
   * stage: times VGRFineStepFactor). */
  double StepLengthMM{ 0.0 };
  /** VRT and VGR, every stage but the last: the ray step times this (>= 1;
   * the coarse stages compare on a coarser, smoother detector). */
  double CoarseRenderStepFactor{ 2.0 };
  /** Coarse-to-fine: one stage per entry, each the X-ray smoothing sigma in
   * mm on the detector; the rendered modes compare on a detector shrunk so
   * that its pixel is at most CoarsePixelMM (every stage but the last) /
   * FinePixelMM (the last stage). Empty (the default, with InitialStep empty
   * too) picks the schedule from the size of the registered region
   * (ResolveXRayStageSchedule): the largest edge of the significant voxels'
   * bounding box (PreparedXRayCT::RegionExtentMM) below WideScheduleExtentMM
   * (one vertebra, a small object) gives SmoothingSigmaMM {2, 0.75} with
   * InitialStep {4, 1}; at or above it (the whole lumbar spine, about 180 mm
   * long) the wider first stage SmoothingSigmaMM {4, 2, 0.75} with
   * InitialStep {8, 4, 1}: a large object needs the wider capture, a small
   * one diverges with it (docs/results/phantom.md).
   * Set both vectors (one entry per stage) to fix the schedule. */
  std::vector<double> SmoothingSigmaMM{};
  double              CoarsePixelMM{ 4.0 };
  double              FinePixelMM{ 2.0 };
  /** VGR's last stage, which dominates VGR's cost: its detector pixel (mm,
   * at most, as FinePixelMM, which stays that of VRT and NVGC), its ray step
   * (StepLengthMM, or the CT's smallest spacing, times VGRFineStepFactor, >= 1)
   * and its final best-neighbour step (as MinimumStep). A VGR evaluation's
   * cost follows the number of rays far more than their step, hence the
   * coarser pixels (docs/results/phantom.md, the settings tried). With one
   * view (no depth) a smaller final step is more accurate. */
  double VGRFinePixelMM{ 2.4 };
  double VGRFineStepFactor{ 1.5 };
  double VGRMinimumStep{ 0.2 };
  /** Initial best-neighbour step per stage (1 = 1 mm / 1 degree); empty =
   * from the region's size, as SmoothingSigmaMM. */
  std::vector<double> InitialStep{};
  /** The region size (mm, largest bounding-box edge of the significant
   * voxels) from which the automatic schedule is the wide one (see
   * SmoothingSigmaMM). On the full phantom: the whole lumbar spine (L1-L5)
   * 176 mm, L3 alone 92 mm. The box is the raw one, over every significant
   * voxel: without a label map, stray strong edges (table, skin) far from the
   * spine enlarge it; with --labels it covers the registered vertebrae only.
   * To force a schedule, set SmoothingSigmaMM and InitialStep. */
  double WideScheduleExtentMM{ 120.0 };
  /** Every mode but VRT (whose full DRR per evaluation makes extra first
   * stages dear): the first stage (of several) also runs from the start
   * moved by +-FirstStageStartOffset (1 = 1 mm / 1 degree) along each
   * translation, then each rotation parameter (up to 12 extra starts, in that
   * order), and the best first-stage results go on to the next stages
   * (FirstStageCandidates): FirstStageExtraStarts with two or more views,
   * SingleViewFirstStageExtraStarts with one. The failures they remove are
   * first-stage optima (biplanar VGR and AP-only VGC on independent X-rays:
   * docs/xray.md). */
  unsigned int FirstStageExtraStarts{ 6 };
  unsigned int SingleViewFirstStageExtraStarts{ 12 };
  /** With the first stage's extra starts: the best this many of its results
   * that lie apart (each more than the stage's initial step, scaled, from
   * the others on some parameter) each go on through the later stages, and
   * the lowest value of the last stage run decides. The coarse first stage
   * alone can rank a look-alike place above the true one that the finer
   * stages tell apart. 1: the best first-stage result only. */
  unsigned int FirstStageCandidates{ 2 };
  /** With one labelled vertebra (PreparedXRayCT::NeighbourOffsetsCT): after
   * the rounds, every stage again (without extra starts) from the result
   * moved in CT space by the offset to each labelled neighbour (an end
   * vertebra: also the opposite way); a move is taken only with a lower
   * final value (XRayRegistrationResult::LevelShift); only with views that
   * fix the depth. Off by default: it repaired the starts that ended on the
   * next vertebra of an independent synthetic spine, but on our phantom the
   * neighbour's position scored better than the true one from every start
   * (docs/xray.md): the value alone does not tell look-alike vertebrae apart. */
  bool CheckNeighbouringLevels{ false };
  /** Rounds of the whole coarse-to-fine schedule: each after the first runs
   * every stage again from the result so far (the first stage with its extra
   * starts about it) and is kept only with a lower final value; only with
   * views that fix the depth. 1 = one. */
  unsigned int Rounds{ 2 };
  /** VGR with views that fix the depth and two or more stages: after the
   * rounds, the schedule runs again from the initial pose with VGC's coarse
   * stages (splatting, with their extra starts; cheap) in place of VGR's,
   * then, unless that ends within the last stage's initial step of the
   * result so far, VGR's last stage; the lower final VGR value is kept (so
   * the result is never worse than without). VGR's failures on SpineReg's
   * phantom were rotation optima of its own first stage, from starts that
   * VGC's coarse stages capture (docs/xray.md). Their evaluations count in
   * the stages' StageEvaluations. */
  bool   VGRCaptureWithVGC{ true };
  double FirstStageStartOffset{ 8.0 };
  /** With views that leave the depth weakly determined (one view:
   * XRayRegistrationResult::DepthWeaklyDetermined), the best-neighbour
   * search moves the three rotations and the translation across the first
   * view's central ray only (BestNeighborOptimizerv4::SetSearchDirections),
   * and the first stage's extra starts move across the ray and about the
   * axes: the anatomy at the registered region's centroid keeps the depth it
   * has at the initial pose, whatever the rotation. Left free, the measure pulled the depth
   * 10-18 mm from the truth, and the magnification that goes with it put the
   * in-plane error of AP-only VGC above 2 mm (docs/xray.md). CMA-ES and
   * Powell search all six parameters. */
  bool HoldDepthWithOneView{ true };
  /** First stage (of several) by CMA-ES whatever the optimiser of the others. */
  bool CMAESFirstStage{ false };
  /** Best-neighbour search: pattern moves along the direction of the last
   * two moves (BestNeighborOptimizerv4::PatternMoves), so that a valley
   * diagonal to the parameter axes costs a few moves, not a crawl; the same
   * optimum in about half the evaluations (docs/results/phantom.md). */
  bool PatternMoves{ true };
  /** Final step (1 = 1 mm / 1 degree). */
  double MinimumStep{ 0.05 };
  /** Evaluation budget over all stages. */
  unsigned int MaximumEvaluations{ 8000 };
  /** Threads (0 = ITK's default). */
  unsigned int NumberOfThreads{ 0 };
  /** CMA-ES: population per generation (0 = 12, which 1, 2, 3, 4, 6 and 12
   * ranks or threads divide) and seed of its sampling. The initial sigma of
   * each stage is InitialStep[stage] / 2 (1 = 1 mm / 1 degree); a stage ends
   * when sigma falls below MinimumStep / 2 or the values stop changing. */
  unsigned int CMAESPopulationSize{ 0 };
  unsigned int Seed{ 1 };
  /** MPI context of this process, or null. With several ranks, rank 0 runs
   * RegisterXRay() and every other rank ServeXRayRegistration() with the same
   * inputs: the population of every best-neighbour / CMA-ES iteration is then
   * shared out over the ranks (each evaluates members k mod size == rank on
   * NumberOfThreads threads); the result equals the one-process result. */
  MPIContext * MPI{ nullptr };
  /** Called after each optimiser iteration with the stage, the evaluations,
   * the best value and the time so far (RegistrationProgressReporter turns it
   * into ITK ProgressEvents); empty for none. */
  RegistrationProgressCallback Progress;
};

/** The CT side of an X-ray registration, prepared once and reused for any
 * number of RegisterXRay() calls (the evaluation protocol, several methods or
 * views): the gradient volume (Sobel of the windowed attenuation, significant
 * voxels, octree, and for VRT the attenuation image) and the rotation centre. */
struct PreparedXRayCT
{
  GradientVolume::ConstPointer Volume;
  /** The same volume restricted to the strongest voxels
   * (CoarseSignificantVoxelFraction of the eligible ones), for the coarse
   * stages of VGC and NVGC; shares the dense images and has no empty-block
   * cells (splatting reads neither). */
  GradientVolume::ConstPointer CoarseVolume;
  /** Centroid of the registered region (the labelled vertebra, every label,
   * or the CT's centre without labels), in CT space. */
  Point<double, 3> CentroidCT;
  /** With one labelled vertebra registered: the CT-space offsets from its
   * centroid to those of its labelled neighbours (label - 1, label + 1, where
   * present) and the label step of each (-1, +1), for the wrong-level check. */
  std::vector<Vector<double, 3>> NeighbourOffsetsCT;
  std::vector<int>               NeighbourLevelSteps;
  /** Largest edge (mm, CT space) of the significant voxels' bounding box:
   * the size of the registered region that picks the automatic stage schedule. */
  double RegionExtentMM{ 0.0 };
  /** Seconds PrepareXRayCT() took. */
  double Seconds{ 0.0 };
  /** The settings it was made with (RegisterXRay checks they match). */
  double WindowMinimumHU{ 0.0 };
  double WindowMaximumHU{ 0.0 };
  double MuWater{ 0.0 };
  double SignificantVoxelFraction{ 0.0 };
};

/** Builds the gradient volume and centroid once (GradientVolumeFilter with the
 * window, mu_water, significant fraction and mask settings of options).
 * \param ct CT in HU. \param labels label map on the CT grid, or null.
 * \param level label to register (0 = every non-zero label).
 * \param options the window, mu_water, fraction, mask dilation and threads.
 * \param keepAttenuation also keep the windowed attenuation image (needed by VRT).
 * \param buildBricks also build the gradient bricks of the occupied empty-block
 * cells (needed by VGR, GradientVolumeFilter::BuildBricks; the other methods
 * never read them).
 * Throws an itk::ExceptionObject on bad input (empty CT, NaN, label map on
 * another grid, absent label, a threshold that keeps no voxel). */
SpineRegVolumeGradient_EXPORT PreparedXRayCT
PrepareXRayCT(const CTImageType *             ct,
              const LabelImageType *          labels,
              int                             level,
              const XRayRegistrationOptions & options = XRayRegistrationOptions(),
              bool                            keepAttenuation = true,
              bool                            buildBricks = true);

/** The options with the coarse-to-fine schedule filled in: unchanged where
 * SmoothingSigmaMM and InitialStep are set, else the narrow or the wide
 * schedule by prepared.RegionExtentMM against options.WideScheduleExtentMM
 * (see XRayRegistrationOptions::SmoothingSigmaMM). Throws when only one of
 * the two vectors is set or their sizes differ. */
SpineRegVolumeGradient_EXPORT XRayRegistrationOptions
ResolveXRayStageSchedule(const PreparedXRayCT & prepared, const XRayRegistrationOptions & options);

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
  /** Processor time of this process (all its threads, std::clock) over the
   * optimisation (not the CT preparation): on a busy machine the wall-clock time overstates
   * the cost; with one thread this is the time an idle core would take. */
  double CPUSeconds{ 0.0 };
  /** Convergence: after each optimiser iteration / CMA-ES generation, the number of
   * metric evaluations used so far and the best value so far of the optimised
   * measure (lower is better, as the optimiser sees it). Non-increasing within
   * one coarse-to-fine stage; evaluations are cumulative over the stages, in
   * order. The stages differ in measure (X-ray smoothing, detector grid,
   * significant-voxel set), so values are comparable within one stage only:
   * each stage starts with one entry (best-neighbour and Powell: its initial
   * value; CMA-ES: its first generation's best), and HistoryStageStarts holds
   * the index of that entry. The last entry is (Evaluations, MetricFinal). */
  std::vector<std::pair<SizeValueType, double>> History;
  /** Index into History of the first entry of each stage run, in order: the
   * stages of the first round, then those of each further round (Rounds) and
   * of each wrong-level candidate (CheckNeighbouringLevels). */
  std::vector<SizeValueType> HistoryStageStarts;
  /** The stage schedule used (ResolveXRayStageSchedule): X-ray smoothing
   * sigma (mm) and initial step of each stage. */
  std::vector<double> StageSmoothingSigmaMM;
  std::vector<double> StageInitialStep;
  /** PreparedXRayCT::RegionExtentMM, from which the schedule was chosen. */
  double RegionExtentMM{ 0.0 };
  /** Per stage (coarse to fine, every run of a stage together): metric
   * evaluations, wall-clock seconds and processor seconds (std::clock, all
   * threads) of its optimiser runs; CPU / evaluations is the cost of one
   * evaluation of that stage. */
  std::vector<SizeValueType> StageEvaluations;
  std::vector<double>        StageSeconds;
  std::vector<double>        StageCPUSeconds;
  /** True when the views leave the translation along the rays poorly
   * determined: one view, or central rays (source to the registered region's
   * centroid) less than 30 degrees apart. The registration then measures the
   * in-plane pose (ComputeInPlaneTargetRegistrationError); a shift along
   * DepthDirection (unit, world; the first view's ray) changes the images
   * little (docs/xray.md). */
  bool DepthWeaklyDetermined{ false };
  /** The wrong-level check's move taken: 0 none, +1 / -1 the result moved
   * by the offset to the next / previous label. */
  int                    LevelShift{ 0 };
  itk::Vector<double, 3> DepthDirection{ 0.0 };
};

/** Rigid 2D/3D registration of a CT (or one labelled vertebra) to one or more
 * X-ray views by the volume-gradient methods (PrepareXRayCT() then the
 * overload below; Seconds includes the preparation).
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

/** The same with a prepared CT: only the optimisation is timed (Seconds,
 * PreprocessingSeconds = 0); the X-ray gradient images are still computed per
 * call (milliseconds).
 * \param prepared from PrepareXRayCT() (with keepAttenuation for VRT, buildBricks for VGR).
 * \param xrays one image per view. \param views the views.
 * \param method VRT, VGR, VGC or NormalizedVGC. \param optimizer the search.
 * \param init initial world-to-CT pose (null = identity).
 * \param options the registration settings (the CT settings are those of prepared). */
SpineRegVolumeGradient_EXPORT XRayRegistrationResult
RegisterXRay(const PreparedXRayCT &                                 prepared,
             const std::vector<ProjectionImageType::ConstPointer> & xrays,
             const std::vector<XRayViewGeometry> &                  views,
             XRayRegistrationMethodEnum                             method,
             XRayOptimizerEnum                                      optimizer,
             const RigidTransformType *                             init,
             const XRayRegistrationOptions &                        options = XRayRegistrationOptions());

/** On an MPI worker rank (options.MPI with rank > 0): builds the same metrics
 * as RegisterXRay() on rank 0 from the same arguments and evaluates rank 0's
 * populations until it shuts down. If the setup fails, rank 0's first batch
 * fails with the reason. Returns 0 after a clean shutdown. */
SpineRegVolumeGradient_EXPORT int
ServeXRayRegistration(const PreparedXRayCT &                                 prepared,
                      const std::vector<ProjectionImageType::ConstPointer> & xrays,
                      const std::vector<XRayViewGeometry> &                  views,
                      XRayRegistrationMethodEnum                             method,
                      const RigidTransformType *                             init,
                      const XRayRegistrationOptions &                        options);

/** Target registration error seen by one view: RMS over the points of the
 * component of the error perpendicular to the view's ray through the point
 * (what a single view can observe; the component along the ray, depth, is
 * not). Errors are measured in the world: for each world point p (at the true
 * pose), e = estimate^-1(truth(p)) - p.
 * \param estimate, truth world-to-CT transforms. \param worldPoints targets in
 * world space. \param view the view. Throws on an empty point list. */
SpineRegVolumeGradient_EXPORT double
ComputeInPlaneTargetRegistrationError(const RigidTransformType *            estimate,
                                      const RigidTransformType *            truth,
                                      const std::vector<Point<double, 3>> & worldPoints,
                                      const XRayViewGeometry &              view);

/** The report as JSON text (the fields of docs/formats.md, "Registration reports"). */
SpineRegVolumeGradient_EXPORT std::string
XRayRegistrationResultToJSON(const XRayRegistrationResult & result, XRayRegistrationMethodEnum method);

} // namespace spinereg
} // namespace itk

#endif
