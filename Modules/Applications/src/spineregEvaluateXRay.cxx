/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
// spinereg evaluate xray: register-xray's method and optimiser from random
// starts; the paper's table (Wein et al. 2005): pose errors, mTRE, success,
// time, evaluations, and the in-plane error one view can observe.
#include "spineregEvaluateRigid.h"
#include "spineregReport.h"

#include "itkSpineRegLabelUtilities.h"
#include "itkSpineRegRigidPose.h"
#include "itkSpineRegXRayRegistration.h"

#include <algorithm>

namespace spinereg
{
using namespace itk::spinereg;

namespace
{
class XRayEvaluation : public XRayCaseEvaluation
{
public:
  void
  SetupXRays(const Arguments & a, const EvaluationCase &, int level) override
  {
    m_Method = XRayRegistrationMethodFromString(a.Get("method", "vgc"));
    const std::string optimizerName = a.Get("optimizer", "best-neighbor");
    try
    {
      m_Optimizer = XRayOptimizerFromString(optimizerName);
    }
    catch (const itk::ExceptionObject &)
    {
      throw UsageError("--optimizer must be best-neighbor, cmaes or powell, not \"" + optimizerName + "\"");
    }
    // --views ap | lat | ap,lat (the case holds ap then lat)
    m_ViewNames = a.Get("views", "ap,lat");
    std::vector<ProjectionImageType::ConstPointer> chosenXRays;
    std::vector<itk::XRayViewGeometry>             chosenViews;
    for (const std::string v : { "ap", "lat" })
    {
      if (m_ViewNames == v || m_ViewNames == "ap,lat" || m_ViewNames == "lat,ap")
      {
        chosenXRays.push_back(m_XRays[v == "ap" ? 0 : 1]);
        chosenViews.push_back(m_Views[v == "ap" ? 0 : 1]);
      }
    }
    if (chosenViews.empty())
    {
      throw UsageError("--views must be ap, lat or ap,lat, not \"" + m_ViewNames + "\"");
    }
    m_XRays = chosenXRays;
    m_Views = chosenViews;
    SuccessMM = 2.0;
    Protocol = (m_Views.size() == 1 ? "single-view (" + m_ViewNames + ")" : std::string("biplanar")) + " X-ray, " +
               XRayRegistrationMethodToString(m_Method) + " with " + XRayOptimizerToString(m_Optimizer) +
               ", success = bbox-TRE (RMS over the box corners) < 2 mm";
    Level = level;
    if (level > 0)
    {
      Levels = { level };
    }
  }

  void
  Prepare(const Arguments & a, const EvaluationCase & c, const RigidTransformType * reference) override
  {
    // The CT's gradient volume is built once for every trial. The stage
    // schedule is RegisterXRay's, from the registered region's size: the wide
    // one for the whole spine, the narrow one for a vertebra.
    m_Options.NumberOfThreads = Threads;
    m_Options.MaximumCTSpacingMM = a.GetDoubleInRange("max-ct-spacing", m_Options.MaximumCTSpacingMM, 0.0, 100.0);
    m_XRayCT = PrepareXRayCT(c.CT,
                             c.Labels,
                             Level,
                             m_Options,
                             m_Method == XRayRegistrationMethodEnum::VRT,
                             m_Method == XRayRegistrationMethodEnum::VGR);
    // The registered vertebrae's box corners in the world.
    auto inverse = InvertRigid(reference);
    for (const auto & info : c.Info)
    {
      if (Levels.empty() || std::find(Levels.begin(), Levels.end(), info.Label) != Levels.end())
      {
        for (const auto & corner : info.Corners)
        {
          m_XRayTargets.push_back(inverse->TransformPoint(corner));
        }
      }
    }
    if (Level > 0)
    {
      // mTRE: the mean error over the registered vertebra's voxels (at most about 20000 of them).
      m_VertebraVoxels = VertebraVoxelSample(c, Level);
    }
  }

  RigidTransformType::Pointer
  Register(const TrialStart & s, Trial & trial, double & routeSeconds) override
  {
    XRayRegistrationOptions o = m_Options;
    o.Seed = static_cast<unsigned>(s.Seed);
    o.CheckNeighbouringLevels = s.Args.Has("level-check");
    o.HoldDepthWithOneView = !s.Args.Has("free-depth");
    const auto                  r = RegisterXRay(m_XRayCT, m_XRays, m_Views, m_Method, m_Optimizer, s.Start, o);
    RigidTransformType::Pointer estimate = r.Transform;
    trial.LevelShift = r.LevelShift;
    trial.Evaluations = static_cast<double>(r.Evaluations);
    trial.CPUSeconds = r.CPUSeconds;
    trial.StageEvaluations = r.StageEvaluations;
    trial.StageCPUSeconds = r.StageCPUSeconds;
    const auto e = ComputeRigidPoseError(estimate, s.Reference, s.CentreWorld);
    trial.TranslationMM = e.TranslationMM;
    trial.RotationDegrees = e.RotationDegrees;
    if (!m_VertebraVoxels.empty())
    {
      trial.VoxelTRE = MeanTargetRegistrationError(estimate, s.Reference, m_VertebraVoxels);
    }
    for (const auto & view : m_Views)
    {
      trial.InPlaneTRE +=
        ComputeInPlaneTargetRegistrationError(estimate, s.Reference, m_XRayTargets, view) / m_Views.size();
    }
    return estimate;
  }

  void
  WriteTables(const Arguments &          a,
              const std::vector<Trial> & results,
              const EvaluationSummary &  summary,
              std::ostringstream &       md,
              nlohmann::json &           j) const override
  {
    WriteLevelShiftLine(results, !a.Has("level-check"), md, j);
    // The paper's table (Wein et al. 2005): pose errors, mTRE, success, time,
    // evaluations; plus the error one view can observe (perpendicular to its rays).
    std::vector<double> te, re, ip, ev, cpu, vt, vtOK;
    for (const auto & r : results)
    {
      vt.push_back(r.VoxelTRE);
      if (r.Success)
      {
        vtOK.push_back(r.VoxelTRE);
      }
      te.push_back(r.TranslationMM);
      re.push_back(r.RotationDegrees);
      ip.push_back(r.InPlaneTRE);
      ev.push_back(r.Evaluations);
      cpu.push_back(r.CPUSeconds);
    }
    const size_t inPlaneOK = CountBelow(ip, SuccessMM);
    j["in_plane_success_rate"] = static_cast<double>(inPlaneOK) / summary.Trials;
    const bool oneView = m_Views.size() == 1;
    md << "\n| X-ray measure | value |\n|---|---|\n"
       << "| views | " << m_ViewNames
       << (oneView ? " (one view: the depth along its rays is weakly determined; judge by the in-plane error)" : "")
       << " |\n"
       << "| translation error mean (std) | " << FormatNumber(Mean(te), 2) << " ("
       << FormatNumber(StandardDeviation(te), 2) << ") mm |\n"
       << "| rotation error mean (std) | " << FormatNumber(Mean(re), 2) << " ("
       << FormatNumber(StandardDeviation(re), 2) << ") deg |\n"
       << "| bbox-TRE mean (std) | " << FormatNumber(Mean(summary.Final), 2) << " ("
       << FormatNumber(StandardDeviation(summary.Final), 2) << ") mm |\n";
    if (!m_VertebraVoxels.empty())
    {
      md << "| mTRE over the vertebra's voxels mean (std), all trials | " << FormatNumber(Mean(vt), 2) << " ("
         << FormatNumber(StandardDeviation(vt), 2) << ") mm |\n"
         << "| mTRE over the vertebra's voxels mean (max), successful trials | "
         << (vtOK.empty() ? std::string("-")
                          : FormatNumber(Mean(vtOK), 2) + " (" +
                              FormatNumber(*std::max_element(vtOK.begin(), vtOK.end()), 2) + ") mm")
         << " |\n";
      j["voxel_tre_mean"] = Mean(vt);
      j["voxel_tre_std"] = StandardDeviation(vt);
      j["voxel_tre_successes_mean"] = vtOK.empty() ? 0.0 : Mean(vtOK);
      j["trial_voxel_tre"] = vt;
    }
    md << "| in-plane TRE mean (std) | " << FormatNumber(Mean(ip), 2) << " (" << FormatNumber(StandardDeviation(ip), 2)
       << ") mm |\n"
       << "| in-plane success (in-plane TRE < " << FormatNumber(SuccessMM, 0) << " mm) | "
       << FormatNumber(100.0 * inPlaneOK / summary.Trials, 1) << " % |\n"
       << "| median time per registration | " << FormatNumber(Median(summary.Seconds), 3) << " s (CPU "
       << FormatNumber(Median(cpu), 3) << " s, " << Threads << " thread(s) asked) |\n"
       << "| mean evaluations | " << FormatNumber(Mean(ev), 0) << " |\n"
       << "| CT preparation (once, not in the times) | " << FormatNumber(m_XRayCT.Seconds, 2) << " s, "
       << m_XRayCT.Volume->Voxels.size() << " significant voxels |\n";
    // Where the time goes: per stage, the mean evaluations and CPU seconds of
    // a registration and their ratio (the CPU cost of one evaluation).
    const size_t stages = results.empty() ? 0 : results.front().StageEvaluations.size();
    for (size_t s = 0; s < stages; ++s)
    {
      double evaluations = 0.0, cpuSeconds = 0.0;
      for (const auto & r : results)
      {
        evaluations += s < r.StageEvaluations.size() ? static_cast<double>(r.StageEvaluations[s]) : 0.0;
        cpuSeconds += s < r.StageCPUSeconds.size() ? r.StageCPUSeconds[s] : 0.0;
      }
      evaluations /= static_cast<double>(results.size());
      cpuSeconds /= static_cast<double>(results.size());
      md << "| stage " << s + 1 << " of " << stages << ": mean evaluations, CPU | " << FormatNumber(evaluations, 0)
         << ", " << FormatNumber(cpuSeconds, 3) << " s ("
         << FormatNumber(evaluations > 0.0 ? 1000.0 * cpuSeconds / evaluations : 0.0, 2) << " ms per evaluation) |\n";
      j["stage_evaluations_mean"].push_back(evaluations);
      j["stage_cpu_seconds_mean"].push_back(cpuSeconds);
    }
    j["views"] = m_ViewNames;
    j["optimizer"] = XRayOptimizerToString(m_Optimizer);
    j["translation_error_mean"] = Mean(te);
    j["translation_error_std"] = StandardDeviation(te);
    j["rotation_error_mean"] = Mean(re);
    j["rotation_error_std"] = StandardDeviation(re);
    j["in_plane_tre_mean"] = Mean(ip);
    j["in_plane_tre_std"] = StandardDeviation(ip);
    j["in_plane_success_rate"] = double(inPlaneOK) / summary.Trials;
    j["seconds_median"] = Median(summary.Seconds);
    j["cpu_seconds_median"] = Median(cpu);
    j["evaluations_mean"] = Mean(ev);
    j["preparation_seconds"] = m_XRayCT.Seconds;
    for (const auto & r : results)
    {
      j["trial_in_plane_tre"].push_back(r.InPlaneTRE);
    }
  }

private:
  std::string                        m_ViewNames;
  XRayRegistrationMethodEnum         m_Method = XRayRegistrationMethodEnum::VGC;
  XRayOptimizerEnum                  m_Optimizer = XRayOptimizerEnum::BestNeighbor;
  XRayRegistrationOptions            m_Options;
  PreparedXRayCT                     m_XRayCT;
  PointListType                      m_XRayTargets;
  std::vector<itk::Point<double, 3>> m_VertebraVoxels;
};
} // namespace

std::unique_ptr<RigidEvaluationMode>
MakeXRayEvaluation()
{
  return std::make_unique<XRayEvaluation>();
}
} // namespace spinereg
