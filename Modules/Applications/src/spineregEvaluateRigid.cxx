/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
// spinereg evaluate xray|us|gaussian: the random-start protocol of the rigid
// routes on a phantom case directory. Each trial starts from the true pose
// composed with a random rigid offset (uniform in +-range per translation and
// rotation component, about the registered region's centre), registers, and
// measures the TRE of every vertebra (RMS over the 8 corners of its bounding
// box); the modes (RigidEvaluationMode) register and add their own tables.
#include "spineregEvaluateRigid.h"
#include "spineregReport.h"

#include "itkSpineRegCaseTruth.h"
#include "itkSpineRegIO.h"
#include "itkSpineRegLabelUtilities.h"
#include "itkSpineRegRigidPose.h"

#include <algorithm>
#include <chrono>
#include <cmath>

namespace spinereg
{
using namespace itk::spinereg;

bool
RigidEvaluationMode::Succeeded(const Trial & trial) const
{
  return Mean(trial.TRE) < SuccessMM;
}

void
XRayCaseEvaluation::Setup(const Arguments & a, const std::string & dir, const EvaluationCase & c)
{
  ReadCaseXRays(dir, m_XRays, m_Views);
  SetupXRays(a, c, ParseEvaluationLevel(a, c));
}

void
ReadCaseXRays(const std::string &                              dir,
              std::vector<ProjectionImageType::ConstPointer> & xrays,
              std::vector<itk::XRayViewGeometry> &             views)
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

int
ParseEvaluationLevel(const Arguments & a, const EvaluationCase & c)
{
  if (!a.Has("level"))
  {
    return 0;
  }
  const int level = VertebraLabelFromName(a.Get("level"), c.Info);
  if (level < 0)
  {
    throw UsageError("--level must be a vertebra name such as L3");
  }
  GetLabelInfo(c.Labels, level);
  return level;
}

void
WriteLevelShiftLine(const std::vector<Trial> & results, bool off, std::ostringstream & md, nlohmann::json & j)
{
  size_t shifted = 0;
  for (const auto & r : results)
  {
    shifted += r.LevelShift != 0 ? 1 : 0;
    j["trial_evaluations"].push_back(r.Evaluations);
    j["trial_level_shift"].push_back(r.LevelShift);
  }
  md << "\nWrong-level check: "
     << (off
           ? std::string("off")
           : "another level taken on " + std::to_string(shifted) + " of " + std::to_string(results.size()) + " starts")
     << ".\n";
}

int
RunEvaluateRigid(const Arguments & a, const std::string & name)
{
  CheckOutputLocations(a, { "out", "json" });
  const std::string        dir = a.Get("data");
  const EvaluationProtocol protocol = ParseEvaluationProtocol(a);
  const auto [trials, seed, rangeMM, rangeDeg] = protocol;
  const unsigned threads = ParseThreads(a);
  auto           c = LoadEvaluationCase(dir);

  // What is registered, and what counts as success.
  std::unique_ptr<RigidEvaluationMode> modePointer = name == "xray"       ? MakeXRayEvaluation()
                                                     : name == "us"       ? MakeUltrasoundEvaluation()
                                                     : name == "gaussian" ? MakeGaussianEvaluation()
                                                                          : nullptr;
  if (!modePointer)
  {
    throw UsageError(name + " is not a mode of evaluate (xray, us, groupwise, gaussian)");
  }
  RigidEvaluationMode & mode = *modePointer;
  mode.Threads = threads;
  mode.Setup(a, dir, c);

  // The rotation centre of the random offsets: the registered region's centre in the world.
  const auto * reference = TruePose(c, mode.Level);
  const auto   centreWorld = InvertRigid(reference)->TransformPoint(RegionCentre(c, mode.Levels));

  // The CT side of the registration, once for every trial.
  mode.Prepare(a, c, reference);

  // --write-transforms DIR: every start and result, written as one folder once all trials ran.
  const std::string transformDir = a.Get("write-transforms", "");
  std::vector<std::pair<RigidTransformType::Pointer, RigidTransformType::Pointer>> trialTransforms;
  RandomStartGenerator                                                             starts(protocol);
  std::vector<Trial>                                                               results;
  ProgressPrinter::Pointer                                                         progress = ProgressPrinter::New();
  progress->SetStage("evaluate " + name, std::to_string(trials) + " trials");
  for (long t = 0; t < trials; ++t)
  {
    Trial trial;
    auto  start = starts.NextStart(reference, centreWorld);
    trial.InitialTRE = Mean(VertebraTREs(c, start, mode.Levels));
    const auto t0 = std::chrono::steady_clock::now();
    double     routeSeconds = -1.0; // the route's own time, where it reports one
    const auto estimate =
      mode.Register({ a, c, TrialSeed(protocol, t), start, reference, centreWorld }, trial, routeSeconds);
    trial.Seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() - trial.VgrSeconds;
    if (routeSeconds >= 0.0)
    {
      trial.Seconds = routeSeconds;
    }
    trialTransforms.emplace_back(start, estimate);
    trial.TRE = VertebraTREs(c, estimate, mode.Levels);
    trial.Success = mode.Succeeded(trial);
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
    if (mode.Levels.empty() || std::find(mode.Levels.begin(), mode.Levels.end(), info.Label) != mode.Levels.end())
    {
      shown.push_back(info.Label);
    }
  }
  std::vector<double> initial, final, seconds;
  std::vector<bool>   success;
  for (const auto & r : results)
  {
    initial.push_back(r.InitialTRE);
    final.push_back(Mean(r.TRE));
    seconds.push_back(r.Seconds);
    success.push_back(r.Success);
  }
  const size_t       successes = static_cast<size_t>(std::count(success.begin(), success.end(), true));
  std::ostringstream md;
  md << "# spinereg evaluate " << name << "\n\n"
     << "Case `" << dir << "`; " << mode.Protocol << "; " << trials << " starts, uniform +-" << rangeMM << " mm / +-"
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
  j["mode"] = name;
  j["data"] = dir;
  j["protocol"] = mode.Protocol;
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
  const auto bins = SuccessByInitialTRE(initial, success);
  for (size_t b = 0; b < bins.size(); ++b)
  {
    const bool last = b + 1 == bins.size();
    md << "| " << bins[b].Lower << (last ? "+" : "-" + FormatNumber(bins[b].Upper, 0)) << " | " << bins[b].Trials
       << " | "
       << (bins[b].Trials ? FormatNumber(100.0 * bins[b].Successes / bins[b].Trials, 1) + " %" : std::string("-"))
       << " |\n";
  }
  for (const auto & r : results)
  {
    j["trial_initial_tre"].push_back(r.InitialTRE);
    j["trial_final_tre"].push_back(Mean(r.TRE));
    j["trial_success"].push_back(r.Success);
    j["trial_seconds"].push_back(r.Seconds);
  }
  EvaluationSummary summary;
  summary.Trials = trials;
  summary.Successes = successes;
  summary.Initial = initial;
  summary.Final = final;
  summary.Seconds = seconds;
  summary.Threads = threads;
  mode.WriteTables(a, results, summary, md, j);
  WriteEvaluationResults(a, md.str(), j.dump(2) + "\n");
  return 0;
}
} // namespace spinereg
