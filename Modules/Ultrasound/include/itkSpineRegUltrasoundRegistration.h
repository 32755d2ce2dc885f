/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkSpineRegUltrasoundRegistration_h
#define itkSpineRegUltrasoundRegistration_h

#include "SpineRegUltrasoundExport.h"
#include "itkSpineRegTypes.h"
#include "itkUltrasoundSimulationKernel.h"

#include <string>
#include <vector>

namespace itk
{
namespace spinereg
{
/** Settings of RegisterUltrasoundRigid.
 * \ingroup SpineRegUltrasound */
struct SpineRegUltrasound_EXPORT UltrasoundRigidRegistrationOptions
{
  /** Evaluation-grid shrink factors, coarse to fine (multi-resolution). */
  std::vector<unsigned int> ShrinkFactors{ 4, 2 };
  /** Maximum (1+1)-ES iterations per level (last value repeats if shorter). */
  std::vector<unsigned int> IterationsPerLevel{ 300, 200 };
  /** Initial search radii of the first level (mm, rad); later levels start at
   * LevelRadiusFactor times these. */
  double InitialTranslationRadius{ 4.0 };
  double InitialRotationRadius{ 0.07 };
  double LevelRadiusFactor{ 0.35 };
  /** Optimiser: ITK's (1+1)-ES (default: a local search, which is what
   * works with LC2's landscape on the test data) or CMA-ES (SpineRegOptimizers;
   * its wider sampling found spurious LC2 optima far from the truth there). */
  enum class OptimizerType
  {
    CMAES,
    OnePlusOne
  };
  OptimizerType Optimizer{ OptimizerType::OnePlusOne };
  /** Maximum metric evaluations per level (CMA-ES). */
  std::vector<unsigned int> EvaluationsPerLevel{ 600, 300 };
  /** CMA-ES bounds: the search stays within these of the initial pose (mm, rad). */
  double SearchRangeMM{ 25.0 };
  double SearchRangeRadians{ 0.44 };
  /** Poses whose overlap with the CT is below this fraction of the field of
   * view are rejected (LC2Metric::MinimumOverlapFraction). */
  double MinimumOverlapFraction{ 0.5 };
  /** CMA-ES population size (0 = 4 + 3 ln 6 = 9) and IPOP restarts per level. */
  unsigned int PopulationSize{ 0 };
  unsigned int NumberOfRestarts{ 0 };
  /** Stop a level when the search step falls below this (mm; rotations
   * measured as InitialTranslationRadius/InitialRotationRadius mm per rad). */
  double Epsilon{ 0.02 };
  /** Seed of the optimiser's random generator (results are reproducible). */
  unsigned int Seed{ 1 };
  /** Probe: a curvilinear fan if set; otherwise the linear beam direction argument is used. */
  bool                    UseProbeGeometry{ false };
  UltrasoundProbeGeometry Probe;
  /** Optional ultrasound field-of-view mask (on the ultrasound grid). */
  const UltrasoundMaskImageType * Mask{ nullptr };
  /** Patch-wise LC2 on the finest level. */
  bool         UsePatchLC2{ false };
  unsigned int PatchRadius{ 3 };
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
};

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
