/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
// spinereg evaluate us: the rigid ultrasound registration (LC2) from random
// starts; success when every scored vertebra's TRE is below 3 mm.
#include "spineregEvaluateRigid.h"
#include "spineregGroupwise.h"

#include "itkSpineRegIO.h"
#include "itkSpineRegUltrasoundRegistration.h"

namespace spinereg
{
using namespace itk::spinereg;

namespace
{
class UltrasoundEvaluation : public RigidEvaluationMode
{
public:
  void
  Setup(const Arguments &, const std::string & dir, const EvaluationCase & c) override
  {
    m_Ultrasound = ReadImage<UltrasoundImageType>(dir + "/us.nii.gz", "ultrasound");
    m_Beam = ReadCaseBeamDirection(dir);
    SuccessMM = 3.0;
    Protocol = "rigid ultrasound (LC2), success = every scored vertebra's TRE < 3 mm";
    // A case that says which vertebrae its ultrasound covers scores those.
    Levels = c.Truth.ScoredLabels;
  }

  RigidTransformType::Pointer
  Register(const TrialStart & s, Trial & trial, double & routeSeconds) override
  {
    UltrasoundRigidRegistrationOptions o;
    o.MaximumNumberOfThreads = Threads;
    o.Seed = static_cast<unsigned>(s.Seed);
    o.CheckNeighbouringLevels = !s.Args.Has("no-level-check");
    ParseUltrasoundRigidMeasures(s.Args, o);
    const auto r = RegisterUltrasoundRigid(s.Case.CT, m_Ultrasound, m_Beam, s.Case.Labels, s.Start, o);
    trial.Evaluations = static_cast<double>(r.Evaluations);
    trial.LevelShift = r.LevelShift;
    return r.Transform;
  }

  /** Every scored vertebra's TRE below SuccessMM. */
  bool
  Succeeded(const Trial & trial) const override
  {
    return AllBelow(trial.TRE, SuccessMM);
  }

  void
  WriteTables(const Arguments &          a,
              const std::vector<Trial> & results,
              const EvaluationSummary &,
              std::ostringstream & md,
              nlohmann::json &     j) const override
  {
    WriteLevelShiftLine(results, a.Has("no-level-check"), md, j);
  }

private:
  UltrasoundImageType::Pointer m_Ultrasound;
  itk::Vector<double, 3>       m_Beam;
};
} // namespace

std::unique_ptr<RigidEvaluationMode>
MakeUltrasoundEvaluation()
{
  return std::make_unique<UltrasoundEvaluation>();
}
} // namespace spinereg
