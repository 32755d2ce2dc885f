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
#include "itkSpineRegProgress.h"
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
  /** Per groupwise level, the factor of Sigma (the last value repeats): by
   * default the first level searches on LC2 alone (capture: each vertebra
   * finds its own optimum, wherever the springs would hold it back) and the
   * second refines from there with the springs (consistency: a vertebra the
   * ultrasound shows poorly follows its neighbours). */
  std::vector<double> SigmaScalePerLevel{ 0.0, 1.0 };
  /** Evaluation-grid shrink factors of the groupwise levels, coarse to fine;
   * empty (the default): ShrinkFactorsForSpacing(LevelSpacingMM, the
   * ultrasound). */
  std::vector<unsigned int> ShrinkFactors;
  /** Evaluation-grid spacing (mm) of the groupwise levels, coarse to fine,
   * used when ShrinkFactors is empty. One level on a grid of about 1.2 mm
   * (0.6 mm ultrasound: shrink 2; 0.8 mm: shrink 2; 1.6 mm: shrink 1): the
   * blocks start at the rigid result, a few millimetres from their poses, so
   * no coarser level is needed for capture, and the ultrasound's own grid
   * costs about 7 times more per evaluation for no measured gain in
   * success (docs/groupwise.md). */
  std::vector<double> LevelSpacingMM{ 1.2, 1.2 };
  /** Evaluation-grid spacing (mm) of the rigid step's levels, coarse to
   * fine: when non-empty, Rigid.ShrinkFactors becomes
   * ShrinkFactorsForSpacing(this, the ultrasound); empty (the default): the
   * rigid step's own ShrinkFactors, as RegisterUltrasoundRigid. */
  std::vector<double> RigidLevelSpacingMM;
  /** CMA-ES evaluation budget per level and run (the last value repeats),
   * per vertebra on a vertebra-wise level (VertebraWisePerLevel): 500 for
   * each vertebra's 6 parameters on the first level, 900 for the joint
   * refinement with the springs (docs/groupwise.md). */
  std::vector<unsigned int> EvaluationsPerLevel{ 500, 900 };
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
   * evaluation budget; the level keeps the best (lowest -BCLC2). */
  std::vector<unsigned int> RunsPerLevel{ 1 };
  /** Per groupwise level (the last value repeats): true searches each
   * vertebra alone, in block order, with its 6 parameters and the others
   * held where they are (ParameterSubsetMetric): RunsPerLevel runs of
   * EvaluationsPerLevel evaluations per vertebra, the best kept. false: one
   * joint search of all 6 n parameters. By default the first level (LC2
   * alone) is vertebra-wise: a vertebra far from the rigid pose is reached
   * where the joint 18-parameter search stalled (dev_groupwise's L3), and
   * the refining level is joint, with the springs
   * (docs/results/groupwise.md). */
  std::vector<bool> VertebraWisePerLevel{ true, false };
  /** A vertebra-wise level searches the vertebrae from the middle one
   * outward; with this on, each vertebra after the middle one first tries
   * the pose of its inner neighbour (as found just before: the two moved
   * together, their joint unbent) and starts its search there when that
   * scores better than where it is. A change of curvature turns the spine
   * about its joints, so a vertebra far from the middle has moved with its
   * neighbours, further than the rigid pose's error at the middle; one
   * evaluation per vertebra (UltrasoundGroupwiseRegistrationResult::
   * VertebraeChained says which started attached). */
  bool ChainedStarts{ true };
  /** Depth check before every level after the first: the previous level's
   * best pose with the whole spine (every block) moved along the beam by +d
   * and -d, for each d of this list (mm), is evaluated on the new level's
   * grid; the best of these poses starts the level when it beats the
   * unmoved pose (UltrasoundGroupwiseRegistrationResult::DepthShiftMM says
   * which). Empty: off. Two evaluations per value; it catches a coarse
   * level's false optimum with the whole spine too deep (the simulation
   * measure on SpineReg's phantom). */
  std::vector<double> DepthCheckShiftsMM{ 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0 };
  /** Never worse than the rigid start where the ultrasound does not say so:
   * after the last level, each vertebra in turn goes back to the rigid pose
   * (the others where they are) and stays there when that scores at least
   * as well (-BCLC2 not higher: only its own patches and springs change).
   * Returned in UltrasoundGroupwiseRegistrationResult::VertebraeKeptAtRigid;
   * its evaluations count in Evaluations and end History. */
  bool KeepUnsupportedVertebraeAtRigid{ true };
  /** Stop when the CMA-ES step falls below this (mm-equivalent). */
  double Epsilon{ 0.02 };
  /** Seed of CMA-ES (the rigid step uses Rigid.Seed). */
  unsigned int Seed{ 1 };
  /** As Rigid.Progress, for the groupwise levels (the rigid step reports
   * through Rigid.Progress; set both for the whole run). */
  RegistrationProgressCallback Progress;
  /** Threads (0 = default): one single-threaded metric clone per thread evaluates the population. */
  unsigned int MaximumNumberOfThreads{ 0 };
  /** Poses overlapping fewer than this fraction of the field of view are rejected. */
  double MinimumOverlapFraction{ 0.5 };
  /** The similarity of each groupwise level (the last value repeats), as
   * the rigid step's (UltrasoundRigidRegistrationOptions::MeasureType) on the
   * composed CT: by default the intensity-gradient patches with the beam
   * feature (GroupwiseLC2Metric::UseIntensityGradientPatchLC2), which peak at
   * the truth on ultrasound made by independent software where the
   * simulation's LC2 does not (docs/ultrasound.md). */
  std::vector<UltrasoundRigidRegistrationOptions::MeasureType> MeasurePerLevel{
    UltrasoundRigidRegistrationOptions::MeasureType::IntensityGradientBeamPatches
  };
  /** Patch half-width (mm) of each groupwise level (the last value repeats):
   * r = this over the level's grid spacing, rounded, at least 1. */
  std::vector<double> PatchHalfWidthMM{ 5.0 };
  /** The intensity-gradient patches' bone-echo depth (mm; 0: none): each
   * patch's fit also has the beam-facing gradient summed over this depth
   * above each voxel, so a bone echo thicker than the CT's edge (the
   * scanner's pulse, reverberation) is explained from the bone's surface
   * down instead of pulling the vertebra deeper along the beam
   * (IntensityGradientPatchLC2::SetGradientFeatures). Default 2 mm: a
   * pulse of a few wavelengths and its first reverberation. */
  double EchoDepthMM{ 2.0 };
  /** Bone-interface voxels take the fitted mean of U (GroupwiseLC2Metric). */
  bool FitBoneInterfaceValue{ true };
  /** Compositing: true (default): the soft tissue stays at the rigid pose
   * (the CT with its vertebrae filled, sampled at the rigid result) and each
   * block carries its own vertebra and the tissue within TissueShellMM of it
   * (VertebraCompositingFilter::SetBackgroundTransform, SetTissueShellMM);
   * false: each box's soft tissue (the vertebra's box, BoxMarginMM around
   * its label) moves with its vertebra. A shell of attached tissue is right
   * both where the spine bends (the tissue bends with it) and where vertebrae
   * move inside still tissue (line scans of Testing/Groupwise/spinereg_gw_scan
   * --line: docs/groupwise.md, docs/results/groupwise.md). */
  bool   SoftTissueBackground{ true };
  double TissueShellMM{ 3.0 };
  /** Coupling gel: the air around the body (CT voxels below AirThresholdHU
   * connected to the CT's border) becomes CouplingGelHU before both steps
   * (ReplaceOutsideAirWithCouplingGel). The probe couples through gel, so an
   * ultrasound shows no air above the skin (the phantom's field of view
   * starts at the skin); left as air, the skin-air step (|grad mu| far above
   * tau) is a total reflector wherever it falls inside the dilated field of
   * view and occludes whole scan lines, which makes LC2 jump with sub-voxel
   * shifts of the soft tissue along the beam (docs/results/phantom.md). */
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
  /** The labels of the vertebrae that KeepUnsupportedVertebraeAtRigid put
   * back at the rigid pose (their groupwise pose scored no better). */
  std::vector<int> VertebraeKeptAtRigid;
  /** The labels of the vertebrae that ChainedStarts started at their inner
   * neighbour's pose (on any vertebra-wise level). */
  std::vector<int> VertebraeChained;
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
