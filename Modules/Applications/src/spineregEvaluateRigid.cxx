/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
// spinereg evaluate xray|us|gaussian: the random-start protocols of the rigid
// routes on a phantom case directory. Each trial starts from the true pose
// composed with a random rigid offset (uniform in +-range per translation and
// rotation component, about the registered region's centre), registers, and
// measures the TRE of every vertebra (RMS over the 8 corners of its bounding box).
#include "spineregArguments.h"
#include "spineregEvaluate.h"
#include "spineregGroupwise.h"
#include "spineregReport.h"

#include "itkRadiativeGaussianRegistration.h"
#include "itkSpineRegCaseTruth.h"
#include "itkSpineRegIO.h"
#include "itkSpineRegLabelUtilities.h"
#include "itkSpineRegRigidPose.h"
#include "itkSpineRegUltrasoundRegistration.h"
#include "itkSpineRegXRayRegistration.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <random>
#include <sstream>

namespace spinereg
{
using namespace itk::spinereg;
namespace
{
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

double
median(std::vector<double> v)
{
  std::sort(v.begin(), v.end());
  return v.empty() ? 0.0 : (v.size() % 2 ? v[v.size() / 2] : 0.5 * (v[v.size() / 2 - 1] + v[v.size() / 2]));
}

} // namespace

int
RunEvaluateRigid(const Arguments & a, const std::string & mode)
{
  CheckOutputLocations(a, { "out", "json" });
  const std::string dir = a.Get("data");
  const auto [trials, seed, rangeMM, rangeDeg] = ParseEvaluationProtocol(a);
  const unsigned threads = ParseThreads(a);
  auto           c = LoadEvaluationCase(dir);

  // What is registered, and what counts as success.
  std::vector<int>                               levels;
  double                                         successMM = 2.0;
  std::string                                    protocol;
  std::vector<ProjectionImageType::ConstPointer> xrays;
  std::vector<itk::XRayViewGeometry>             views;
  UltrasoundImageType::Pointer                   us;
  itk::Vector<double, 3>                         beam;
  XRayRegistrationMethodEnum                     method = XRayRegistrationMethodEnum::VGC;
  XRayOptimizerEnum                              xrayOptimizer = XRayOptimizerEnum::BestNeighbor;
  std::string                                    viewNames;
  int                                            level = 0;
  if (mode == "xray" || mode == "gaussian")
  {
    for (const std::string v : { "ap", "lat" })
    {
      auto view = ReadView(dir + "/view_" + v + ".json");
      auto xray = ReadImage<ProjectionImageType>(dir + "/xray_" + v + ".mha", "X-ray");
      view.CheckImageMatches(xray, "X-ray " + v);
      xrays.push_back(xray.GetPointer());
      views.push_back(view);
    }
  }
  if (a.Has("level"))
  {
    level = VertebraLabelFromName(a.Get("level"), c.Info);
    if (level < 0)
    {
      throw UsageError("--level must be a vertebra name such as L3");
    }
    GetLabelInfo(c.Labels, level);
  }
  if (mode == "xray")
  {
    method = XRayRegistrationMethodFromString(a.Get("method", "vgc"));
    const std::string optimizerName = a.Get("optimizer", "best-neighbor");
    try
    {
      xrayOptimizer = XRayOptimizerFromString(optimizerName);
    }
    catch (const itk::ExceptionObject &)
    {
      throw UsageError("--optimizer must be best-neighbor, cmaes or powell, not \"" + optimizerName + "\"");
    }
    // --views ap | lat | ap,lat (the case holds ap then lat)
    viewNames = a.Get("views", "ap,lat");
    std::vector<ProjectionImageType::ConstPointer> chosenXRays;
    std::vector<itk::XRayViewGeometry>             chosenViews;
    for (const std::string v : { "ap", "lat" })
    {
      if (viewNames == v || viewNames == "ap,lat" || viewNames == "lat,ap")
      {
        chosenXRays.push_back(xrays[v == "ap" ? 0 : 1]);
        chosenViews.push_back(views[v == "ap" ? 0 : 1]);
      }
    }
    if (chosenViews.empty())
    {
      throw UsageError("--views must be ap, lat or ap,lat, not \"" + viewNames + "\"");
    }
    xrays = chosenXRays;
    views = chosenViews;
    successMM = 2.0;
    protocol = (views.size() == 1 ? "single-view (" + viewNames + ")" : std::string("biplanar")) + " X-ray, " +
               XRayRegistrationMethodToString(method) + " with " + XRayOptimizerToString(xrayOptimizer) +
               ", success = bbox-TRE (RMS over the box corners) < 2 mm";
    if (level > 0)
    {
      levels = { level };
    }
  }
  else if (mode == "us")
  {
    us = ReadImage<UltrasoundImageType>(dir + "/us.nii.gz", "ultrasound");
    beam = ReadCaseBeamDirection(dir);
    successMM = 3.0;
    protocol = "rigid ultrasound (LC2), success = every scored vertebra's TRE < 3 mm";
    // A case that says which vertebrae its ultrasound covers scores those.
    levels = c.Truth.ScoredLabels;
  }
  else if (mode == "gaussian")
  {
    if (level == 0)
    {
      level = c.Info[c.Info.size() / 2].Label;
    }
    levels = { level };
    successMM = 2.0;
    protocol = "Gaussian reconstruction + 3D/3D, vertebra " + VertebraName(level, c.Info) +
               ", success = mTRE over the vertebra's voxels < 2 mm";
  }
  else
  {
    throw UsageError(mode + " is not a mode of evaluate (xray, us, groupwise, gaussian)");
  }

  // The rotation centre of the random offsets: the registered region's centre in the world.
  itk::Point<double, 3> centreCT;
  centreCT.Fill(0.0);
  {
    double n = 0;
    for (const auto & info : c.Info)
    {
      if (levels.empty() || std::find(levels.begin(), levels.end(), info.Label) != levels.end())
      {
        for (unsigned d = 0; d < 3; ++d)
        {
          centreCT[d] += info.Centroid[d];
        }
        n += 1;
      }
    }
    for (unsigned d = 0; d < 3; ++d)
    {
      centreCT[d] /= n;
    }
  }
  const auto * reference = level > 0 && c.Truth.Vertebrae.count(level) ? c.Truth.Vertebrae.at(level).GetPointer()
                                                                       : c.Truth.Global.GetPointer();
  const auto   centreWorld = InvertRigid(reference)->TransformPoint(centreCT);

  // xray: the CT's gradient volume is built once for every trial.
  XRayRegistrationOptions xrayOptions;
  xrayOptions.NumberOfThreads = threads;
  // The stage schedule is RegisterXRay's, from the registered region's size:
  // the wide one for the whole spine, the narrow one for a vertebra.
  PreparedXRayCT xrayCT;
  PointListType  xrayTargets; // the registered vertebrae's box corners in the world
  if (mode == "xray")
  {
    xrayCT = PrepareXRayCT(c.CT,
                           c.Labels,
                           level,
                           xrayOptions,
                           method == XRayRegistrationMethodEnum::VRT,
                           method == XRayRegistrationMethodEnum::VGR);
    auto inverse = InvertRigid(reference);
    for (const auto & info : c.Info)
    {
      if (levels.empty() || std::find(levels.begin(), levels.end(), info.Label) != levels.end())
      {
        for (const auto & corner : info.Corners)
        {
          xrayTargets.push_back(inverse->TransformPoint(corner));
        }
      }
    }
  }

  // gaussian: the preoperative part (prior fit, 3D/3D target) once for every
  // trial (--prior caches the fit across runs), the truth vertebra, its voxels;
  // with --compare-vgr the CT's gradient volume for VGR on the same vertebra.
  GaussianRegistrationOptions        gaussianOptions;
  GaussianVertebraPreparation        gaussianCT;
  DensityImageType::Pointer          truthVertebra;
  std::vector<itk::Point<double, 3>> vertebraVoxels;
  const bool                         compareVGR = mode == "gaussian" && a.Has("compare-vgr");
  PreparedXRayCT                     vgrCT;
  XRayRegistrationOptions            vgrOptions;
  vgrOptions.NumberOfThreads = threads;
  if ((mode == "xray" && level > 0) || mode == "gaussian")
  {
    // mTRE: the mean error over the registered vertebra's voxels (at most about 20000 of them).
    vertebraVoxels = LabelVoxelPoints(c.Labels, level, 1);
    if (vertebraVoxels.size() > 20000)
    {
      vertebraVoxels = LabelVoxelPoints(c.Labels, level, static_cast<unsigned>(vertebraVoxels.size() / 20000 + 1));
    }
  }
  if (mode == "gaussian")
  {
    if (threads > 0)
    {
      // The route's projectors, voxelizers and v4 metric take ITK's default thread count.
      itk::MultiThreaderBase::SetGlobalDefaultNumberOfThreads(threads);
    }
    gaussianOptions.Reconstruction.PoseMeasure = ParsePoseMeasure(a);
    gaussianCT = PrepareGaussianVertebra(c.CT, c.Labels, level, gaussianOptions, a.Get("prior", ""));
    gaussianOptions.Prior = gaussianCT.Prior;
    gaussianOptions.Target = gaussianCT.Target.GetPointer();
    truthVertebra = gaussianCT.Target;
    if (compareVGR)
    {
      vgrCT = PrepareXRayCT(c.CT, c.Labels, level, vgrOptions, false);
    }
  }

  // --write-transforms DIR: every start and result, written as one folder once all trials ran.
  const std::string transformDir = a.Get("write-transforms", "");
  std::vector<std::pair<RigidTransformType::Pointer, RigidTransformType::Pointer>> trialTransforms;
  std::mt19937                                                                     rng(static_cast<unsigned>(seed));
  std::vector<Trial>                                                               results;
  ProgressPrinter::Pointer                                                         progress = ProgressPrinter::New();
  progress->SetStage("evaluate " + mode, std::to_string(trials) + " trials");
  for (long t = 0; t < trials; ++t)
  {
    Trial trial;
    auto  start = PerturbedStart(reference, centreWorld, rangeMM, rangeDeg, rng);
    trial.InitialTRE = Mean(VertebraTREs(c, start, levels));
    const auto                  t0 = std::chrono::steady_clock::now();
    double                      gaussianSeconds = -1.0; // RegisterGaussian's Seconds (gaussian mode)
    RigidTransformType::Pointer estimate;
    if (mode == "xray")
    {
      XRayRegistrationOptions o = xrayOptions;
      o.Seed = static_cast<unsigned>(seed + t + 1);
      o.CheckNeighbouringLevels = a.Has("level-check");
      const auto r = RegisterXRay(xrayCT, xrays, views, method, xrayOptimizer, start, o);
      estimate = r.Transform;
      trial.LevelShift = r.LevelShift;
      trial.Evaluations = static_cast<double>(r.Evaluations);
      trial.CPUSeconds = r.CPUSeconds;
      trial.StageEvaluations = r.StageEvaluations;
      trial.StageCPUSeconds = r.StageCPUSeconds;
      const auto e = ComputeRigidPoseError(estimate, reference, centreWorld);
      trial.TranslationMM = e.TranslationMM;
      trial.RotationDegrees = e.RotationDegrees;
      if (!vertebraVoxels.empty())
      {
        trial.VoxelTRE = MeanTargetRegistrationError(estimate, reference, vertebraVoxels);
      }
      for (const auto & view : views)
      {
        trial.InPlaneTRE +=
          ComputeInPlaneTargetRegistrationError(estimate, reference, xrayTargets, view) / views.size();
      }
    }
    else if (mode == "us")
    {
      UltrasoundRigidRegistrationOptions o;
      o.MaximumNumberOfThreads = threads;
      o.Seed = static_cast<unsigned>(seed + t + 1);
      o.CheckNeighbouringLevels = !a.Has("no-level-check");
      ParseUltrasoundRigidMeasures(a, o);
      const auto r = RegisterUltrasoundRigid(c.CT, us, beam, c.Labels, start, o);
      estimate = r.Transform;
      trial.Evaluations = static_cast<double>(r.Evaluations);
      trial.LevelShift = r.LevelShift;
    }
    else
    {
      const auto r = RegisterGaussian(c.CT, c.Labels, level, xrays, views, start, gaussianOptions);
      estimate = r.Transform;
      gaussianSeconds = r.Seconds;
      trial.CPUSeconds = r.ReconstructionCPUSeconds + r.RegistrationCPUSeconds;
      trial.Evaluations = r.Evaluations;
      trial.VoxelTRE = MeanTargetRegistrationError(estimate, reference, vertebraVoxels);
      trial.ReconstructionVoxelTRE = MeanTargetRegistrationError(r.ReconstructionTransform, reference, vertebraVoxels);
      const auto q = ComputeReconstructionQuality(r.Reconstruction, reference, truthVertebra);
      trial.ReconSSIM = q.SSIM;
      trial.ReconPSNR = q.PSNR;
      if (compareVGR)
      {
        const auto v = RegisterXRay(
          vgrCT, xrays, views, XRayRegistrationMethodEnum::VGR, XRayOptimizerEnum::BestNeighbor, start, vgrOptions);
        trial.VgrVoxelTRE = MeanTargetRegistrationError(v.Transform, reference, vertebraVoxels);
        trial.VgrSeconds = v.Seconds;
        trial.VgrCPUSeconds = v.CPUSeconds;
      }
    }
    trial.Seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() - trial.VgrSeconds;
    if (gaussianSeconds >= 0.0)
    {
      // The route's own time (reconstruction + registration), not the scoring
      // above (voxel TRE, SSIM and PSNR of the reconstruction against the truth).
      trial.Seconds = gaussianSeconds;
    }
    trialTransforms.emplace_back(start, estimate);
    trial.TRE = VertebraTREs(c, estimate, levels);
    trial.Success = true;
    for (double e : trial.TRE)
    {
      trial.Success = trial.Success && e < successMM;
    }
    if (mode != "us")
    {
      trial.Success = Mean(trial.TRE) < successMM;
    }
    if (mode == "gaussian")
    {
      trial.Success = trial.VoxelTRE < successMM;
    }
    results.push_back(trial);
    progress->Report(double(t + 1) / trials);
  }
  progress->Done();
  if (!transformDir.empty())
  {
    WriteDirectoryAtomic(transformDir, [&](const std::string & folder) {
      for (size_t t = 0; t < trialTransforms.size(); ++t)
      {
        WriteTransformAtomic(trialTransforms[t].first, folder + "/start_" + std::to_string(t) + ".tfm");
        WriteTransformAtomic(trialTransforms[t].second, folder + "/result_" + std::to_string(t) + ".tfm");
      }
    });
  }

  // The table.
  std::vector<int> shown;
  for (const auto & info : c.Info)
  {
    if (levels.empty() || std::find(levels.begin(), levels.end(), info.Label) != levels.end())
    {
      shown.push_back(info.Label);
    }
  }
  std::vector<double> initial, final, seconds;
  size_t              successes = 0;
  for (const auto & r : results)
  {
    initial.push_back(r.InitialTRE);
    final.push_back(Mean(r.TRE));
    seconds.push_back(r.Seconds);
    successes += r.Success ? 1 : 0;
  }
  std::ostringstream md;
  md << "# spinereg evaluate " << mode << "\n\n"
     << "Case `" << dir << "`; " << protocol << "; " << trials << " starts, uniform +-" << rangeMM << " mm / +-"
     << rangeDeg << " deg, seed " << seed << ".\n\n"
     << "| measure | value |\n|---|---|\n"
     << "| success rate | " << FormatNumber(100.0 * successes / trials, 1) << " % (" << successes << "/" << trials
     << ") |\n"
     << "| initial TRE mean (std) | " << FormatNumber(Mean(initial), 2) << " ("
     << FormatNumber(StandardDeviation(initial), 2) << ") mm |\n"
     << "| final TRE mean (std), all trials | " << FormatNumber(Mean(final), 2) << " ("
     << FormatNumber(StandardDeviation(final), 2) << ") mm |\n"
     << "| time per registration mean (std) | " << FormatNumber(Mean(seconds), 2) << " ("
     << FormatNumber(StandardDeviation(seconds), 2) << ") s |\n\n"
     << "| vertebra | final TRE mean (mm) | std (mm) | successful trials' mean (mm) |\n|---|---|---|---|\n";
  nlohmann::json j;
  j["mode"] = mode;
  j["data"] = dir;
  j["protocol"] = protocol;
  j["trials"] = trials;
  j["seed"] = seed;
  j["range_mm"] = rangeMM;
  j["range_deg"] = rangeDeg;
  j["success_rate"] = double(successes) / trials;
  j["initial_tre_mean"] = Mean(initial);
  j["final_tre_mean"] = Mean(final);
  j["final_tre_std"] = StandardDeviation(final);
  j["seconds_mean"] = Mean(seconds);
  for (size_t k = 0; k < shown.size(); ++k)
  {
    std::vector<double> all, ok;
    for (const auto & r : results)
    {
      all.push_back(r.TRE[k]);
      if (r.Success)
      {
        ok.push_back(r.TRE[k]);
      }
    }
    md << "| " << VertebraName(shown[k], c.Info) << " | " << FormatNumber(Mean(all), 2) << " | "
       << FormatNumber(StandardDeviation(all), 2) << " | "
       << (ok.empty() ? std::string("-") : FormatNumber(Mean(ok), 2)) << " |\n";
    j["vertebrae"][VertebraName(shown[k], c.Info)] = { { "tre_mean", Mean(all) },
                                                       { "tre_std", StandardDeviation(all) } };
  }
  // Capture range: success by initial TRE.
  md << "\n| initial TRE (mm) | trials | success |\n|---|---|---|\n";
  for (int bin = 0; bin < 5; ++bin)
  {
    const double lo = 5.0 * bin, hi = bin == 4 ? 1e9 : 5.0 * (bin + 1);
    size_t       n = 0, s = 0;
    for (const auto & r : results)
    {
      if (r.InitialTRE >= lo && r.InitialTRE < hi)
      {
        ++n;
        s += r.Success ? 1 : 0;
      }
    }
    md << "| " << lo << (bin == 4 ? "+" : "-" + FormatNumber(hi, 0)) << " | " << n << " | "
       << (n ? FormatNumber(100.0 * s / n, 1) + " %" : std::string("-")) << " |\n";
  }
  for (const auto & r : results)
  {
    j["trial_initial_tre"].push_back(r.InitialTRE);
    j["trial_final_tre"].push_back(Mean(r.TRE));
    j["trial_success"].push_back(r.Success);
    j["trial_seconds"].push_back(r.Seconds);
  }
  if (mode == "us" || mode == "xray")
  {
    size_t shifted = 0;
    for (const auto & r : results)
    {
      shifted += r.LevelShift != 0 ? 1 : 0;
      j["trial_evaluations"].push_back(r.Evaluations);
      j["trial_level_shift"].push_back(r.LevelShift);
    }
    md << "\nWrong-level check: "
       << ((mode == "us" ? a.Has("no-level-check") : !a.Has("level-check"))
             ? std::string("off")
             : "another level taken on " + std::to_string(shifted) + " of " + std::to_string(results.size()) +
                 " starts")
       << ".\n";
  }
  if (mode == "xray")
  {
    // The paper's table (Wein et al. 2005): pose errors, mTRE, success, time,
    // evaluations; plus the error one view can observe (perpendicular to its rays).
    std::vector<double> te, re, ip, ev, cpu, vt, vtOK;
    size_t              inPlaneOK = 0;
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
      inPlaneOK += r.InPlaneTRE < successMM ? 1 : 0;
    }
    j["in_plane_success_rate"] = static_cast<double>(inPlaneOK) / trials;
    const bool oneView = views.size() == 1;
    md << "\n| X-ray measure | value |\n|---|---|\n"
       << "| views | " << viewNames
       << (oneView ? " (one view: the depth along its rays is weakly determined; judge by the in-plane error)" : "")
       << " |\n"
       << "| translation error mean (std) | " << FormatNumber(Mean(te), 2) << " ("
       << FormatNumber(StandardDeviation(te), 2) << ") mm |\n"
       << "| rotation error mean (std) | " << FormatNumber(Mean(re), 2) << " ("
       << FormatNumber(StandardDeviation(re), 2) << ") deg |\n"
       << "| bbox-TRE mean (std) | " << FormatNumber(Mean(final), 2) << " ("
       << FormatNumber(StandardDeviation(final), 2) << ") mm |\n";
    if (!vertebraVoxels.empty())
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
       << "| in-plane success (in-plane TRE < " << FormatNumber(successMM, 0) << " mm) | "
       << FormatNumber(100.0 * inPlaneOK / trials, 1) << " % |\n"
       << "| median time per registration | " << FormatNumber(median(seconds), 3) << " s (CPU "
       << FormatNumber(median(cpu), 3) << " s, " << threads << " thread(s) asked) |\n"
       << "| mean evaluations | " << FormatNumber(Mean(ev), 0) << " |\n"
       << "| CT preparation (once, not in the times) | " << FormatNumber(xrayCT.Seconds, 2) << " s, "
       << xrayCT.Volume->Voxels.size() << " significant voxels |\n";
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
    j["views"] = viewNames;
    j["optimizer"] = XRayOptimizerToString(xrayOptimizer);
    j["translation_error_mean"] = Mean(te);
    j["translation_error_std"] = StandardDeviation(te);
    j["rotation_error_mean"] = Mean(re);
    j["rotation_error_std"] = StandardDeviation(re);
    j["in_plane_tre_mean"] = Mean(ip);
    j["in_plane_tre_std"] = StandardDeviation(ip);
    j["in_plane_success_rate"] = double(inPlaneOK) / trials;
    j["seconds_median"] = median(seconds);
    j["cpu_seconds_median"] = median(cpu);
    j["evaluations_mean"] = Mean(ev);
    j["preparation_seconds"] = xrayCT.Seconds;
    for (const auto & r : results)
    {
      j["trial_in_plane_tre"].push_back(r.InPlaneTRE);
    }
  }
  if (mode == "gaussian")
  {
    // The RadGS-Reg table, and on the same starts the biplanar VGR registration of the vertebra.
    std::vector<double> vt, rt, ss, ps, cpu, ev, vvt, vsec, vcpu;
    size_t              vgrOK = 0;
    double              capture = 0, vgrCapture = 0;
    for (const auto & r : results)
    {
      vt.push_back(r.VoxelTRE);
      rt.push_back(r.ReconstructionVoxelTRE);
      ss.push_back(r.ReconSSIM);
      ps.push_back(r.ReconPSNR);
      cpu.push_back(r.CPUSeconds);
      ev.push_back(r.Evaluations);
      vvt.push_back(r.VgrVoxelTRE);
      vsec.push_back(r.VgrSeconds);
      vcpu.push_back(r.VgrCPUSeconds);
      vgrOK += r.VgrVoxelTRE < successMM ? 1 : 0;
      if (r.Success)
      {
        capture = std::max(capture, r.InitialTRE);
      }
      if (compareVGR && r.VgrVoxelTRE < successMM)
      {
        vgrCapture = std::max(vgrCapture, r.InitialTRE);
      }
    }
    const std::string vgrCol = compareVGR ? " VGR (biplanar, best-neighbour) |" : "";
    const std::string vgrSep = compareVGR ? "---|" : "";
    auto              cell = [&](const std::string & s) { return compareVGR ? " " + s + " |" : std::string(); };
    md << "\n| Gaussian route (and VGR on the same starts) | RadGS-Reg (prior refinement + 3D/3D) |" << vgrCol
       << "\n|---|---|" << vgrSep << "\n"
       << "| success (mTRE over the vertebra's voxels < " << FormatNumber(successMM, 0) << " mm) | "
       << FormatNumber(100.0 * successes / trials, 1) << " % |" << cell(FormatNumber(100.0 * vgrOK / trials, 1) + " %")
       << "\n"
       << "| mTRE over the vertebra's voxels mean (std) | " << FormatNumber(Mean(vt), 2) << " ("
       << FormatNumber(StandardDeviation(vt), 2) << ") mm |"
       << cell(FormatNumber(Mean(vvt), 2) + " (" + FormatNumber(StandardDeviation(vvt), 2) + ") mm") << "\n"
       << "| median mTRE | " << FormatNumber(median(vt), 2) << " mm |" << cell(FormatNumber(median(vvt), 2) + " mm")
       << "\n"
       << "| mTRE of the reconstruction's rigid stage (the 3D/3D start) mean (median) | " << FormatNumber(Mean(rt), 2)
       << " (" << FormatNumber(median(rt), 2) << ") mm |" << cell("-") << "\n"
       << "| capture range (largest initial TRE of a success) | " << FormatNumber(capture, 2) << " mm |"
       << cell(FormatNumber(vgrCapture, 2) + " mm") << "\n"
       << "| reconstruction SSIM mean (std) | " << FormatNumber(Mean(ss), 3) << " ("
       << FormatNumber(StandardDeviation(ss), 3) << ") |" << cell("-") << "\n"
       << "| reconstruction PSNR mean (std) | " << FormatNumber(Mean(ps), 2) << " ("
       << FormatNumber(StandardDeviation(ps), 2) << ") dB |" << cell("-") << "\n"
       << "| time per vertebra, wall mean (median) | " << FormatNumber(Mean(seconds), 3) << " ("
       << FormatNumber(median(seconds), 3) << ") s |"
       << cell(FormatNumber(Mean(vsec), 3) + " (" + FormatNumber(median(vsec), 3) + ") s") << "\n"
       << "| time per vertebra, CPU (all threads) mean (median) | " << FormatNumber(Mean(cpu), 3) << " ("
       << FormatNumber(median(cpu), 3) << ") s |"
       << cell(FormatNumber(Mean(vcpu), 3) + " (" + FormatNumber(median(vcpu), 3) + ") s") << "\n"
       << "| mean evaluations (renders + 3D/3D iterations) | " << FormatNumber(Mean(ev), 0) << " |" << cell("-") << "\n"
       << "| preoperative (once, not in the times) | prior " << (gaussianCT.PriorFromFile ? "read" : "fitted") << ", "
       << gaussianCT.Prior.GetNumberOfGaussians() << " Gaussians, " << FormatNumber(gaussianCT.Seconds, 2) << " s |"
       << cell(compareVGR ? "gradient volume " + FormatNumber(vgrCT.Seconds, 2) + " s" : "") << "\n"
       << "\nThreads asked: " << threads << " (0 = all cores). Wall time counts a busy machine's waits; CPU time is "
       << "the process's processor time during the registration.\n";
    j["voxel_tre_mean"] = Mean(vt);
    j["voxel_tre_std"] = StandardDeviation(vt);
    j["voxel_tre_median"] = median(vt);
    j["capture_range_mm"] = capture;
    j["reconstruction_ssim_mean"] = Mean(ss);
    j["reconstruction_ssim_std"] = StandardDeviation(ss);
    j["reconstruction_psnr_mean"] = Mean(ps);
    j["reconstruction_psnr_std"] = StandardDeviation(ps);
    j["cpu_seconds_mean"] = Mean(cpu);
    j["cpu_seconds_median"] = median(cpu);
    j["seconds_median"] = median(seconds);
    j["evaluations_mean"] = Mean(ev);
    j["number_of_gaussians"] = gaussianCT.Prior.GetNumberOfGaussians();
    j["preparation_seconds"] = gaussianCT.Seconds;
    for (const auto & r : results)
    {
      j["trial_voxel_tre"].push_back(r.VoxelTRE);
      j["trial_reconstruction_voxel_tre"].push_back(r.ReconstructionVoxelTRE);
      j["trial_reconstruction_ssim"].push_back(r.ReconSSIM);
      j["trial_cpu_seconds"].push_back(r.CPUSeconds);
    }
    if (compareVGR)
    {
      j["vgr"] = { { "success_rate", double(vgrOK) / trials },
                   { "voxel_tre_mean", Mean(vvt) },
                   { "voxel_tre_std", StandardDeviation(vvt) },
                   { "voxel_tre_median", median(vvt) },
                   { "capture_range_mm", vgrCapture },
                   { "seconds_mean", Mean(vsec) },
                   { "cpu_seconds_mean", Mean(vcpu) },
                   { "preparation_seconds", vgrCT.Seconds },
                   { "trial_voxel_tre", vvt } };
    }
  }
  WriteEvaluationResults(a, md.str(), j.dump(2) + "\n");
  return 0;
}
} // namespace spinereg
