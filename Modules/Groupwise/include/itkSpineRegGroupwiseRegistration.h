/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkSpineRegGroupwiseRegistration_h
#define itkSpineRegGroupwiseRegistration_h

#include "SpineRegGroupwiseExport.h"
#include "itkBiomechanicalConstraintTerm.h"
#include "itkSpineRegLabelUtilities.h"
#include "itkSpineRegUltrasoundRegistration.h"
#include "itkVertebraRigidParameterization.h"

#include <map>
#include <string>
#include <utility>
#include <vector>

namespace itk
{
namespace spinereg
{
/** Settings of RegisterUltrasoundGroupwise.
 * \ingroup SpineRegGroupwise */
struct SpineRegGroupwise_EXPORT UltrasoundGroupwiseRegistrationOptions
{
  /** The rigid initialisation (RegisterUltrasoundRigid). */
  UltrasoundRigidRegistrationOptions Rigid;
  /** false: skip the rigid step and start the blocks at the given initial pose. */
  bool RigidInitialization{ true };
  /** Weight of the biomechanical energy: BCLC2 = LC2 - Sigma E. */
  double Sigma{ 1.0 };
  /** Evaluation-grid shrink factors of the groupwise levels, coarse to fine;
   * empty: ShrinkFactorsForSpacing(LevelSpacingMM, the ultrasound). The
   * second level refines the first level's best pose on the ultrasound's own
   * grid: on the full phantom (0.8 mm ultrasound) LC2 at shrink 2 puts an end
   * vertebra's optimum 1-2 mm / 2 deg off its true pose (1D scans through
   * the truth of the curved case, spinereg_gw_scan --background --scan), at
   * shrink 1 within 1 mm. Curved case, sigma 1, the same 40 starts (seed
   * 301; spinereg evaluate groupwise --gw-shrink, --gw-evaluations,
   * --gw-runs): {2} 33/40 successes, 1.85 (0.38) mm overall; {2, 1} 40/40,
   * 1.51 (0.26) mm. The same 600 more evaluations on the shrink 2 grid
   * ({2, 2}) gave 34/40, 1.81 (0.32) mm: the grid does it, not the budget.
   * The grid costs about 8 times more per evaluation, which is why the level
   * is short (EvaluationsPerLevel); median time per registration, rigid
   * included, 8.05 s with {2}, 17.0 s with {2, 1}. */
  std::vector<unsigned int> ShrinkFactors{ 2, 1 };
  /** Evaluation-grid spacing (mm) of the groupwise levels, coarse to fine,
   * used when ShrinkFactors is empty (off by default). On the small phantom
   * (1.6 mm ultrasound) shrink 2 (3.2 mm) scored the global pose above the
   * true per-vertebra poses (blocks through the gel CT, gw_small_p5 0.2449
   * against 0.2444, gw_small_curved 0.282 against 0.254) and shrink 1 the
   * truth above it (0.130 against 0.118; 0.147 against 0.135;
   * spinereg_gw_scan --background --gel 0 --smooth 0; since the background's
   * overlap and inpainting, d5c2a25: gw_small_p5 shrink 2 0.2534 global
   * against 0.2860 truth, gw_small_curved still 0.2916 against 0.2762;
   * shrink 1 0.1369 / 0.1574 and 0.1557 / 0.1796), but registering at
   * shrink 1 (a 1.6 mm grid) did not help: gw_small_curved, 4 starts, 1500
   * evaluations, mean TRE sigma = 0 9.45 mm (shrink 2: 8.11), sigma = 1
   * 6.35 mm (7.35), 0/4 successes either way, at about 5 times the
   * groupwise time. */
  std::vector<double> LevelSpacingMM;
  /** Evaluation-grid spacing (mm) of the rigid step's levels, coarse to
   * fine: when non-empty (clear it to use Rigid.ShrinkFactors as given),
   * Rigid.ShrinkFactors becomes ShrinkFactorsForSpacing(this, the
   * ultrasound). RegisterUltrasoundRigid's {4, 2} were chosen on the full
   * phantom (0.8 mm ultrasound: 3.2 and 1.6 mm grids, unchanged here); on the
   * small phantom (1.6 mm) they made a 6.4 mm first grid with a false optimum:
   * 6 protocol starts of gw_small_p5 ended at 31.9 (0.4) mm mean TRE with
   * {4, 2}, at 8.0 (0.4) mm with {2, 1} (the global pose, a perfect rigid
   * result, leaves 8.8 / 6.0 / 8.6 mm there); gw_small_curved 35.6 (5.7) mm
   * on 6 starts with {4, 2}, 5.9 (3.0) mm on 4 with {2, 1}. */
  std::vector<double> RigidLevelSpacingMM{ 3.2, 1.6 };
  /** CMA-ES evaluation budget per level and run (the last value repeats). */
  std::vector<unsigned int> EvaluationsPerLevel{ 3000, 600 };
  /** CMA-ES initial standard deviations (mm, degrees) of every block. */
  double InitialSigmaMM{ 2.0 };
  double InitialSigmaDegrees{ 2.0 };
  /** Bounds: each block stays within these of its start (mm, degrees). */
  double SearchRangeMM{ 12.0 };
  double SearchRangeDegrees{ 12.0 };
  /** CMA-ES population (0 = 4 + 3 ln(6 n)) and IPOP restarts. */
  unsigned int PopulationSize{ 0 };
  unsigned int NumberOfRestarts{ 0 };
  /** Independent CMA-ES runs per level (the last value repeats; 0 counts as
   * 1), each from the level's start with its own seed and the level's whole
   * evaluation budget; the level keeps the best (lowest -BCLC2). One run
   * stops in a worse optimum now and then (the whole spine off by 3-5 mm at a
   * lower LC2); the best of two caught it: thesis protocol, full phantom,
   * sigma 2, 20 starts (seed 3): 18/20 with one run, 20/20 with two; curved
   * case, sigma 1, 12 starts: 9/12 and 11/12. The refining level (half the
   * first level's step, from its best pose) keeps two runs as well: curved
   * case, sigma 1, 40 starts (seed 301), {2, 1} 37/40, 1.61 (0.30) mm, 12.8 s
   * median per registration; {2} 40/40, 1.51 (0.26) mm, 17.0 s. */
  std::vector<unsigned int> RunsPerLevel{ 2 };
  /** Depth check before every level after the first: the previous level's
   * best pose with the whole spine (every block) moved along the beam by +d
   * and -d, for each d of this list (mm), is evaluated on the new level's
   * grid; the best of these poses starts the level when it beats the
   * unmoved pose (UltrasoundGroupwiseRegistrationResult::DepthShiftMM says
   * which). Empty: off. The check costs two evaluations per value. It
   * catches a false optimum of the coarse grid with the whole spine about
   * 3 mm too deep: two of the three failures of the curved case (sigma 1,
   * 100 starts) without it had every vertebra 2.6-3.3 mm off along the beam
   * (seed 1 start 22, seed 101 start 10). With it: 99/100 (97/100 without);
   * the spine moved on 10 of the 100 starts (those two by -2.5 and -2 mm,
   * the others by -2 to +1 mm), all of them successes. */
  std::vector<double> DepthCheckShiftsMM{ 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0 };
  /** Stop when the CMA-ES step falls below this (mm-equivalent). */
  double Epsilon{ 0.02 };
  /** Seed of CMA-ES (the rigid step uses Rigid.Seed). */
  unsigned int Seed{ 1 };
  /** Threads (0 = default): one single-threaded metric clone per thread evaluates the population. */
  unsigned int MaximumNumberOfThreads{ 0 };
  /** Poses overlapping fewer than this fraction of the field of view are rejected. */
  double MinimumOverlapFraction{ 0.5 };
  /** Patch-wise LC2 (GroupwiseLC2Metric::UsePatchLC2) with (2r+1)^3 patches of evaluation voxels. */
  bool         UsePatchLC2{ false };
  unsigned int PatchRadius{ 3 };
  /** Bone-interface voxels take the fitted mean of U (GroupwiseLC2Metric). */
  bool FitBoneInterfaceValue{ true };
  /** Compositing: the soft tissue stays at the rigid pose (the CT with its
   * vertebrae filled, sampled at the rigid result) and each block carries only
   * its own vertebra (VertebraCompositingFilter::SetBackgroundTransform).
   * Without it, each box's soft tissue moves with its vertebra. */
  bool SoftTissueBackground{ true };
  /** Coupling gel: the air around the body (CT voxels below AirThresholdHU
   * connected to the CT's border) becomes CouplingGelHU before both steps
   * (ReplaceOutsideAirWithCouplingGel). The probe couples through gel, so an
   * ultrasound shows no air above the skin (the phantom's field of view
   * starts at the skin); left as air, the skin-air step (|grad mu| far above
   * tau) is a total reflector wherever it falls inside the dilated field of
   * view and occludes whole scan lines, which makes LC2 jump with sub-voxel
   * shifts of the soft tissue along the beam (full perturbed phantom, shrink
   * 2, blocks at the truth: background ty -2/0/+2 mm gave LC2 0.250/0.166/0.110
   * as air, 0.250/0.325/0.302 with gel). */
  bool   CouplingGel{ true };
  double AirThresholdHU{ -500.0 };
  double CouplingGelHU{ 0.0 };
  /** Compositing: margin of each vertebra's box (mm). */
  double BoxMarginMM{ 3.0 };
  /** Stiffness per pair of adjacent vertebrae (internal units); empty = default. */
  std::vector<BiomechanicalConstraintTerm::StiffnessMatrixType> Stiffness;
  /** Rest pose of the springs. */
  BiomechanicalConstraintTerm::RestPoseEnum RestPose{ BiomechanicalConstraintTerm::RestPoseEnum::CT };
  /** The springs' resting spine when it is not the CT's own shape
   * (BiomechanicalConstraintTerm::SetRestShapeTransforms): by vertebra label,
   * the CT-space rigid map (CT point -> resting-spine point) of every
   * registered vertebra; empty (the default): the CT's shape. E.g. the thesis
   * protocol, whose CT vertebrae were displaced by P_v (perturbed CT -> CT),
   * rests at the CT before the displacement: P_v. */
  std::map<int, RigidTransformType::Pointer> RestShape;
  /** Optional ultrasound field-of-view mask. */
  const UltrasoundMaskImageType * Mask{ nullptr };
  /** Without a Mask: the ultrasound's zero voxels are outside the field of
   * view (the phantom's and most scanners' convention). */
  bool FieldOfViewFromNonZero{ true };
  /** Linear probe beam direction is an argument; or a probe geometry here. */
  bool                    UseProbeGeometry{ false };
  UltrasoundProbeGeometry Probe;
  /** Simulation constants. */
  UltrasoundSimulationParameters Simulation;
};

/** What RegisterUltrasoundGroupwise returns. Metric values are -BCLC2 =
 * -LC2 + sigma E on the finest groupwise level's evaluation grid. */
struct SpineRegGroupwise_EXPORT UltrasoundGroupwiseRegistrationResult
{
  /** The rigid initialisation (world -> CT; centre at the spine's centroid). */
  RigidTransformType::Pointer Rigid;
  double                      RigidSeconds{ 0.0 };
  /** One world -> CT transform per vertebra (label), centred on its centroid. */
  VertebraRigidParameterization::Pointer Vertebrae;
  double                                 MetricInitial{ 0.0 };
  double                                 MetricFinal{ 0.0 };
  double                                 LC2Initial{ 0.0 };
  double                                 LC2Final{ 0.0 };
  double                                 EnergyInitial{ 0.0 };
  double                                 EnergyFinal{ 0.0 };
  SizeValueType                          Evaluations{ 0 };
  /** Total time (rigid + groupwise) and the groupwise part alone. */
  double      Seconds{ 0.0 };
  double      GroupwiseSeconds{ 0.0 };
  bool        Converged{ false };
  std::string StopReason;
  /** Convergence of the groupwise step: after each CMA-ES generation, the
   * number of metric evaluations used so far and the best value so far of
   * -BCLC2 (lower is better, as the optimiser sees it). Evaluations are
   * cumulative over the rigid step (whose evaluations come first, so the last
   * entry's count is Evaluations) and over the groupwise levels in order.
   * Levels differ in their evaluation grid, hence in the measure: each level
   * starts with one entry (the evaluations so far, the value at the level's
   * start pose on its own grid), and values are comparable, and
   * non-increasing, within one level only. The last entry is MetricFinal. */
  std::vector<std::pair<SizeValueType, double>> History;
  /** Index into History of each groupwise level's first entry. */
  std::vector<size_t> HistoryLevelStarts;
  /** The depth checks' total move of the spine along the beam (mm, positive:
   * deeper, away from the probe; 0: every check kept the unmoved pose). */
  double DepthShiftMM{ 0.0 };
};

/* ReplaceOutsideAirWithCouplingGel() is declared in itkSpineRegUltrasoundRegistration.h. */

/** Evaluation-grid shrink factors that give grids of about the given spacings
 * on an ultrasound volume: max(1, round(mm / s)) per level, s = the smallest
 * ultrasound spacing. Throws for a null volume, an empty list or a spacing
 * that is not finite and positive.
 * \param spacingMM grid spacing per level (mm), coarse to fine
 * \param us the ultrasound volume (its spacing) */
SpineRegGroupwise_EXPORT std::vector<unsigned int>
                         ShrinkFactorsForSpacing(const std::vector<double> & spacingMM, const UltrasoundImageType * us);

/** A by-label rest shape (UltrasoundGroupwiseRegistrationOptions::RestShape)
 * as BiomechanicalConstraintTerm::SetRestShapeTransforms takes it: one
 * transform per vertebra of `infos`, in their order; empty for an empty map.
 * Throws an ExceptionObject when a vertebra has no (or a null) transform or
 * the map names a vertebra that is not in `infos`.
 * \param infos the vertebrae (ComputeLabelInfo), in block order
 * \param restShape CT-space map (CT point -> resting-spine point) by label */
SpineRegGroupwise_EXPORT std::vector<RigidTransformType::ConstPointer>
                         RestShapeInBlockOrder(const std::vector<LabelInfo> &                     infos,
                                               const std::map<int, RigidTransformType::Pointer> & restShape);

/** Groupwise ultrasound-to-CT registration with the biomechanical constraint
 * (Gill 2009): a rigid LC2 registration (RegisterUltrasoundRigid) from
 * `init`, then every labelled vertebra as its own rigid block (6 n
 * parameters, each block about its vertebra's centroid), optimised with
 * CMA-ES on BCLC2 = LC2 - sigma E (BCLC2Metric), each generation evaluated on a
 * thread pool of single-threaded metric clones. Deterministic for given seeds
 * whatever the number of threads.
 * \param ct CT in HU
 * \param us ultrasound volume
 * \param beamDirection linear probe's beam direction (world)
 * \param labels vertebra labels on the CT grid (required: one block per label)
 * \param init initial pose (world -> CT) or null (identity)
 * \param options see UltrasoundGroupwiseRegistrationOptions
 * Throws an ExceptionObject on bad input. */
SpineRegGroupwise_EXPORT UltrasoundGroupwiseRegistrationResult
RegisterUltrasoundGroupwise(const CTImageType *                            ct,
                            const UltrasoundImageType *                    us,
                            const Vector<double, 3> &                      beamDirection,
                            const LabelImageType *                         labels,
                            const RigidTransformType *                     init,
                            const UltrasoundGroupwiseRegistrationOptions & options);

} // namespace spinereg
} // namespace itk

#endif
