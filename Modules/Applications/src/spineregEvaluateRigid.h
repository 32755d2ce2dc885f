/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef spineregEvaluateRigid_h
#define spineregEvaluateRigid_h

// The rigid evaluate modes (xray, us, gaussian): RunEvaluateRigid
// (spineregEvaluateRigid.cxx) runs the random-start protocol shared by them,
// each mode's RigidEvaluationMode (spineregEvaluateXRay.cxx, ...US.cxx,
// ...Gaussian.cxx) reads its inputs, registers one start and writes its tables.
#include "spineregArguments.h"
#include "spineregEvaluate.h"

#include <nlohmann/json.hpp>

#include <memory>
#include <sstream>
#include <string>
#include <vector>

namespace spinereg
{
/** One start's results; each mode fills its own fields. */
struct Trial
{
  double              InitialTRE{ 0 };
  std::vector<double> TRE;
  double              Seconds{ 0 };
  bool                Success{ false };
  // xray: pose errors about the region's centre, TRE perpendicular to the
  // views' rays (what one view observes), evaluations.
  double TranslationMM{ 0 };
  double RotationDegrees{ 0 };
  double InPlaneTRE{ 0 };
  double Evaluations{ 0 };
  double CPUSeconds{ 0 };
  // us, xray: the wrong-level check's level change (the results' LevelShift).
  int LevelShift{ 0 };
  // xray, per coarse-to-fine stage: evaluations and processor seconds.
  std::vector<itk::SizeValueType> StageEvaluations;
  std::vector<double>             StageCPUSeconds;
  // gaussian: mTRE over the vertebra's voxels (the success criterion), the
  // reconstruction's quality, and the same start registered by VGR (--compare-vgr).
  double VoxelTRE{ 0 };
  // The same for the reconstruction's rigid stage (the 3D/3D registration's start).
  double ReconstructionVoxelTRE{ 0 };
  double ReconSSIM{ 0 };
  double ReconPSNR{ 0 };
  double VgrVoxelTRE{ 0 };
  double VgrSeconds{ 0 };
  double VgrCPUSeconds{ 0 };
};

/** What every trial's scores add up to, for the modes' tables. */
struct EvaluationSummary
{
  long                Trials{ 0 };
  size_t              Successes{ 0 };
  std::vector<double> Initial, Final, Seconds; // per trial: initial and final mean TRE, time
  unsigned            Threads{ 0 };
};

/** What a mode's Register is given for one start. */
struct TrialStart
{
  const Arguments &                         Args;
  const EvaluationCase &                    Case;
  long                                      Seed; // the start's own seed: the protocol's + trial + 1
  const itk::spinereg::RigidTransformType * Start;
  const itk::spinereg::RigidTransformType * Reference; // the true pose the TRE is measured against
  const itk::Point<double, 3> &             CentreWorld;
};

/** One rigid evaluate mode. RunEvaluateRigid calls Setup, Prepare, then
 * Register once per start, then WriteTables. */
class RigidEvaluationMode
{
public:
  virtual ~RigidEvaluationMode() = default;

  /** Reads the mode's inputs and options; sets Levels (empty: every
   * vertebra), Level (0: none), SuccessMM and Protocol. */
  virtual void
  Setup(const Arguments & a, const std::string & dir, const EvaluationCase & c) = 0;
  /** What every trial shares (the CT side), once the reference pose is known. */
  virtual void
  Prepare(const Arguments & a, const EvaluationCase & c, const itk::spinereg::RigidTransformType * reference)
  {
    (void)a;
    (void)c;
    (void)reference;
  }
  /** Registers one start; fills the mode's fields of `trial`;
   * `routeSeconds` >= 0 replaces the trial's wall time. */
  virtual itk::spinereg::RigidTransformType::Pointer
  Register(const TrialStart & s, Trial & trial, double & routeSeconds) = 0;
  /** Whether a trial succeeded: by default the mean of its TREs < SuccessMM. */
  virtual bool
  Succeeded(const Trial & trial) const;
  /** The mode's own tables after the common ones. */
  virtual void
  WriteTables(const Arguments &          a,
              const std::vector<Trial> & results,
              const EvaluationSummary &  summary,
              std::ostringstream &       md,
              nlohmann::json &           j) const = 0;

  std::vector<int> Levels;
  int              Level{ 0 };
  double           SuccessMM{ 2.0 };
  std::string      Protocol;
  unsigned         Threads{ 0 };
};

/** A mode on the case's AP and lateral X-rays (xray, gaussian): Setup reads
 * them (ReadCaseXRays) and --level (ParseEvaluationLevel), then SetupXRays
 * does the mode's part with that level. */
class XRayCaseEvaluation : public RigidEvaluationMode
{
public:
  void
  Setup(const Arguments & a, const std::string & dir, const EvaluationCase & c) final;

protected:
  virtual void
  SetupXRays(const Arguments & a, const EvaluationCase & c, int level) = 0;

  std::vector<itk::spinereg::ProjectionImageType::ConstPointer> m_XRays;
  std::vector<itk::XRayViewGeometry>                            m_Views;
};

std::unique_ptr<RigidEvaluationMode>
MakeXRayEvaluation();
std::unique_ptr<RigidEvaluationMode>
MakeUltrasoundEvaluation();
std::unique_ptr<RigidEvaluationMode>
MakeGaussianEvaluation();

/** The case's AP and lateral X-rays and views, checked against each other. */
void
ReadCaseXRays(const std::string &                                             dir,
              std::vector<itk::spinereg::ProjectionImageType::ConstPointer> & xrays,
              std::vector<itk::XRayViewGeometry> &                            views);

/** --level NAME as a label of the case (0 without --level); a usage error
 * for a name that is not a vertebra of the case. */
int
ParseEvaluationLevel(const Arguments & a, const EvaluationCase & c);

/** The wrong-level check's line (us, xray) and the trials' evaluations and
 * level shifts in the JSON; `off`: the check was not run. */
void
WriteLevelShiftLine(const std::vector<Trial> & results, bool off, std::ostringstream & md, nlohmann::json & j);
} // namespace spinereg

#endif
