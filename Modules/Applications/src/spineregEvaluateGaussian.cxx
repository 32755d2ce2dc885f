/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
// spinereg evaluate gaussian: the Gaussian route (prior refinement, then
// 3D/3D registration) on one vertebra from random starts, optionally beside
// biplanar VGR on the same starts; the RadGS-Reg table.
#include "spineregEvaluateRigid.h"
#include "spineregReport.h"

#include "itkMultiThreaderBase.h"
#include "itkRadiativeGaussianRegistration.h"
#include "itkSpineRegLabelUtilities.h"
#include "itkSpineRegRigidPose.h"
#include "itkSpineRegXRayRegistration.h"

#include <algorithm>

namespace spinereg
{
using namespace itk::spinereg;

namespace
{
class GaussianEvaluation : public XRayCaseEvaluation
{
public:
  void
  SetupXRays(const Arguments &, const EvaluationCase & c, int level) override
  {
    if (level == 0)
    {
      level = c.Info[c.Info.size() / 2].Label;
    }
    Level = level;
    Levels = { level };
    SuccessMM = 2.0;
    Protocol = "Gaussian reconstruction + 3D/3D, vertebra " + VertebraName(level, c.Info) +
               ", success = mTRE over the vertebra's voxels < 2 mm";
  }

  void
  Prepare(const Arguments & a, const EvaluationCase & c, const RigidTransformType *) override
  {
    // The preoperative part (prior fit, 3D/3D target) once for every trial
    // (--prior caches the fit across runs), the truth vertebra, its voxels;
    // with --compare-vgr the CT's gradient volume for VGR on the same vertebra.
    m_CompareVGR = a.Has("compare-vgr");
    m_VGROptions.NumberOfThreads = Threads;
    // mTRE: the mean error over the registered vertebra's voxels (at most about 20000 of them).
    m_VertebraVoxels = VertebraVoxelSample(c, Level);
    if (Threads > 0)
    {
      // The route's projectors, voxelizers and v4 metric take ITK's default thread count.
      itk::MultiThreaderBase::SetGlobalDefaultNumberOfThreads(Threads);
    }
    m_Options.Reconstruction.PoseMeasure = ParsePoseMeasure(a);
    m_Options.MaximumCTSpacingMM = a.GetDoubleInRange("max-ct-spacing", m_Options.MaximumCTSpacingMM, 0.0, 100.0);
    m_VGROptions.MaximumCTSpacingMM = m_Options.MaximumCTSpacingMM;
    m_GaussianCT = PrepareGaussianVertebra(c.CT, c.Labels, Level, m_Options, a.Get("prior", ""));
    m_Options.Prior = m_GaussianCT.Prior;
    m_Options.Target = m_GaussianCT.Target.GetPointer();
    m_TruthVertebra = m_GaussianCT.Target;
    if (m_CompareVGR)
    {
      m_VGRCT = PrepareXRayCT(c.CT, c.Labels, Level, m_VGROptions, false);
    }
  }

  RigidTransformType::Pointer
  Register(const TrialStart & s, Trial & trial, double & routeSeconds) override
  {
    const auto r = RegisterGaussian(s.Case.CT, s.Case.Labels, Level, m_XRays, m_Views, s.Start, m_Options);
    RigidTransformType::Pointer estimate = r.Transform;
    // The route's own time (reconstruction + registration), not the scoring
    // below (voxel TRE, SSIM and PSNR of the reconstruction against the truth).
    routeSeconds = r.Seconds;
    trial.CPUSeconds = r.ReconstructionCPUSeconds + r.RegistrationCPUSeconds;
    trial.Evaluations = r.Evaluations;
    trial.VoxelTRE = MeanTargetRegistrationError(estimate, s.Reference, m_VertebraVoxels);
    trial.ReconstructionVoxelTRE =
      MeanTargetRegistrationError(r.ReconstructionTransform, s.Reference, m_VertebraVoxels);
    const auto q = ComputeReconstructionQuality(r.Reconstruction, s.Reference, m_TruthVertebra);
    trial.ReconSSIM = q.SSIM;
    trial.ReconPSNR = q.PSNR;
    if (m_CompareVGR)
    {
      const auto v = RegisterXRay(m_VGRCT,
                                  m_XRays,
                                  m_Views,
                                  XRayRegistrationMethodEnum::VGR,
                                  XRayOptimizerEnum::BestNeighbor,
                                  s.Start,
                                  m_VGROptions);
      trial.VgrVoxelTRE = MeanTargetRegistrationError(v.Transform, s.Reference, m_VertebraVoxels);
      trial.VgrSeconds = v.Seconds;
      trial.VgrCPUSeconds = v.CPUSeconds;
    }
    return estimate;
  }

  /** The mTRE over the vertebra's voxels below SuccessMM. */
  bool
  Succeeded(const Trial & trial) const override
  {
    return trial.VoxelTRE < SuccessMM;
  }

  void
  WriteTables(const Arguments &          a,
              const std::vector<Trial> & results,
              const EvaluationSummary &  summary,
              std::ostringstream &       md,
              nlohmann::json &           j) const override
  {
    (void)a;
    // The RadGS-Reg table, and on the same starts the biplanar VGR registration of the vertebra.
    std::vector<double> initial, vt, rt, ss, ps, cpu, ev, vvt, vsec, vcpu;
    std::vector<bool>   success, vgrSuccess;
    for (const auto & r : results)
    {
      initial.push_back(r.InitialTRE);
      success.push_back(r.Success);
      vgrSuccess.push_back(m_CompareVGR && r.VgrVoxelTRE < SuccessMM);
      vt.push_back(r.VoxelTRE);
      rt.push_back(r.ReconstructionVoxelTRE);
      ss.push_back(r.ReconSSIM);
      ps.push_back(r.ReconPSNR);
      cpu.push_back(r.CPUSeconds);
      ev.push_back(r.Evaluations);
      vvt.push_back(r.VgrVoxelTRE);
      vsec.push_back(r.VgrSeconds);
      vcpu.push_back(r.VgrCPUSeconds);
    }
    const size_t      vgrOK = CountBelow(vvt, SuccessMM);
    const double      capture = LargestSuccessfulInitialTRE(initial, success);
    const double      vgrCapture = LargestSuccessfulInitialTRE(initial, vgrSuccess);
    const std::string vgrCol = m_CompareVGR ? " VGR (biplanar, best-neighbour) |" : "";
    const std::string vgrSep = m_CompareVGR ? "---|" : "";
    auto              cell = [&](const std::string & s) { return m_CompareVGR ? " " + s + " |" : std::string(); };
    md << "\n| Gaussian route (and VGR on the same starts) | RadGS-Reg (prior refinement + 3D/3D) |" << vgrCol
       << "\n|---|---|" << vgrSep << "\n"
       << "| success (mTRE over the vertebra's voxels < " << FormatNumber(SuccessMM, 0) << " mm) | "
       << FormatNumber(100.0 * summary.Successes / summary.Trials, 1) << " % |"
       << cell(FormatNumber(100.0 * vgrOK / summary.Trials, 1) + " %") << "\n"
       << "| mTRE over the vertebra's voxels mean (std) | " << FormatNumber(Mean(vt), 2) << " ("
       << FormatNumber(StandardDeviation(vt), 2) << ") mm |"
       << cell(FormatNumber(Mean(vvt), 2) + " (" + FormatNumber(StandardDeviation(vvt), 2) + ") mm") << "\n"
       << "| median mTRE | " << FormatNumber(Median(vt), 2) << " mm |" << cell(FormatNumber(Median(vvt), 2) + " mm")
       << "\n"
       << "| mTRE of the reconstruction's rigid stage (the 3D/3D start) mean (median) | " << FormatNumber(Mean(rt), 2)
       << " (" << FormatNumber(Median(rt), 2) << ") mm |" << cell("-") << "\n"
       << "| capture range (largest initial TRE of a success) | " << FormatNumber(capture, 2) << " mm |"
       << cell(FormatNumber(vgrCapture, 2) + " mm") << "\n"
       << "| reconstruction SSIM mean (std) | " << FormatNumber(Mean(ss), 3) << " ("
       << FormatNumber(StandardDeviation(ss), 3) << ") |" << cell("-") << "\n"
       << "| reconstruction PSNR mean (std) | " << FormatNumber(Mean(ps), 2) << " ("
       << FormatNumber(StandardDeviation(ps), 2) << ") dB |" << cell("-") << "\n"
       << "| time per vertebra, wall mean (median) | " << FormatNumber(Mean(summary.Seconds), 3) << " ("
       << FormatNumber(Median(summary.Seconds), 3) << ") s |"
       << cell(FormatNumber(Mean(vsec), 3) + " (" + FormatNumber(Median(vsec), 3) + ") s") << "\n"
       << "| time per vertebra, CPU (all threads) mean (median) | " << FormatNumber(Mean(cpu), 3) << " ("
       << FormatNumber(Median(cpu), 3) << ") s |"
       << cell(FormatNumber(Mean(vcpu), 3) + " (" + FormatNumber(Median(vcpu), 3) + ") s") << "\n"
       << "| mean evaluations (renders + 3D/3D iterations) | " << FormatNumber(Mean(ev), 0) << " |" << cell("-") << "\n"
       << "| preoperative (once, not in the times) | prior " << (m_GaussianCT.PriorFromFile ? "read" : "fitted") << ", "
       << m_GaussianCT.Prior.GetNumberOfGaussians() << " Gaussians, " << FormatNumber(m_GaussianCT.Seconds, 2) << " s |"
       << cell(m_CompareVGR ? "gradient volume " + FormatNumber(m_VGRCT.Seconds, 2) + " s" : "") << "\n"
       << "\nThreads asked: " << Threads << " (0 = all cores). Wall time counts a busy machine's waits; CPU time is "
       << "the process's processor time during the registration.\n";
    j["voxel_tre_mean"] = Mean(vt);
    j["voxel_tre_std"] = StandardDeviation(vt);
    j["voxel_tre_median"] = Median(vt);
    j["capture_range_mm"] = capture;
    j["reconstruction_ssim_mean"] = Mean(ss);
    j["reconstruction_ssim_std"] = StandardDeviation(ss);
    j["reconstruction_psnr_mean"] = Mean(ps);
    j["reconstruction_psnr_std"] = StandardDeviation(ps);
    j["cpu_seconds_mean"] = Mean(cpu);
    j["cpu_seconds_median"] = Median(cpu);
    j["seconds_median"] = Median(summary.Seconds);
    j["evaluations_mean"] = Mean(ev);
    j["number_of_gaussians"] = m_GaussianCT.Prior.GetNumberOfGaussians();
    j["preparation_seconds"] = m_GaussianCT.Seconds;
    for (const auto & r : results)
    {
      j["trial_voxel_tre"].push_back(r.VoxelTRE);
      j["trial_reconstruction_voxel_tre"].push_back(r.ReconstructionVoxelTRE);
      j["trial_reconstruction_ssim"].push_back(r.ReconSSIM);
      j["trial_cpu_seconds"].push_back(r.CPUSeconds);
    }
    if (m_CompareVGR)
    {
      j["vgr"] = { { "success_rate", double(vgrOK) / summary.Trials },
                   { "voxel_tre_mean", Mean(vvt) },
                   { "voxel_tre_std", StandardDeviation(vvt) },
                   { "voxel_tre_median", Median(vvt) },
                   { "capture_range_mm", vgrCapture },
                   { "seconds_mean", Mean(vsec) },
                   { "cpu_seconds_mean", Mean(vcpu) },
                   { "preparation_seconds", m_VGRCT.Seconds },
                   { "trial_voxel_tre", vvt } };
    }
  }

private:
  GaussianRegistrationOptions        m_Options;
  GaussianVertebraPreparation        m_GaussianCT;
  DensityImageType::Pointer          m_TruthVertebra;
  std::vector<itk::Point<double, 3>> m_VertebraVoxels;
  bool                               m_CompareVGR{ false };
  PreparedXRayCT                     m_VGRCT;
  XRayRegistrationOptions            m_VGROptions;
};
} // namespace

std::unique_ptr<RigidEvaluationMode>
MakeGaussianEvaluation()
{
  return std::make_unique<GaussianEvaluation>();
}
} // namespace spinereg
