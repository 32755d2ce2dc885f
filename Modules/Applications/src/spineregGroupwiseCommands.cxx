/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
// spinereg register-us --mode groupwise and spinereg evaluate groupwise
// (Gill 2009: groupwise per-vertebra registration with the biomechanical
// constraint, BCLC2 = LC2 - sigma E).
#include "spineregGroupwise.h"
#include "spineregEvaluate.h"
#include "spineregReport.h"

#include "itkSpineRegGroupwiseRegistration.h"
#include "itkSpineRegIO.h"
#include "itkSpineRegLabelUtilities.h"
#include "itkSpineRegPhantomCase.h"
#include "itkSpineRegRigidPose.h"
#include "itkSpineRegVertebraPerturbation.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <fstream>
#include <iostream>
#include <iterator>
#include <map>
#include <sstream>
#include <utility>

namespace spinereg
{
using namespace itk::spinereg;
using itk::BiomechanicalConstraintTerm;
using itk::VertebraRigidParameterization;


namespace
{
double
sigmaFromArguments(const Arguments & a)
{
  const double s = a.GetDouble("sigma", 1.0);
  if (!std::isfinite(s) || s < 0.0 || s > 1000.0)
  {
    throw UsageError("--sigma must be a number in [0, 1000]");
  }
  return s;
}
} // namespace

/** The settings shared by the command and the evaluation. */
UltrasoundGroupwiseRegistrationOptions
DefaultGroupwiseOptions(unsigned threads, unsigned seed, double sigma)
{
  UltrasoundGroupwiseRegistrationOptions o;
  o.Sigma = sigma;
  o.MaximumNumberOfThreads = threads;
  o.Seed = seed;
  o.Rigid.Seed = seed;
  o.Rigid.MaximumNumberOfThreads = threads;
  return o;
}

/** A comma-separated list of numbers (at least one), each in [lo, hi]. */
std::vector<double>
NumberList(const Arguments & a, const std::string & name, const std::string & fallback, double lo, double hi)
{
  const std::string   text = a.Get(name, fallback);
  std::vector<double> out;
  std::stringstream   in(text);
  std::string         tok;
  while (std::getline(in, tok, ','))
  {
    const double v = ParseDouble(tok, "--" + name);
    if (!(v >= lo && v <= hi))
    {
      throw UsageError("--" + name + " takes numbers in [" + FormatNumber(lo, 6) + ", " + FormatNumber(hi, 6) +
                       "]; got \"" + text + "\"");
    }
    out.push_back(v);
  }
  if (out.empty())
  {
    throw UsageError("--" + name + " needs at least one number");
  }
  return out;
}

namespace
{
/** The CLI word of each measure: the one table both directions read. */
const std::pair<const char *, UltrasoundRigidRegistrationOptions::MeasureType> kMeasureNames[] = {
  { "simulation", UltrasoundRigidRegistrationOptions::MeasureType::Simulation },
  { "simulation-patches", UltrasoundRigidRegistrationOptions::MeasureType::SimulationPatches },
  { "patches", UltrasoundRigidRegistrationOptions::MeasureType::IntensityGradientPatches },
  { "beam-patches", UltrasoundRigidRegistrationOptions::MeasureType::IntensityGradientBeamPatches },
};

/** The CLI word of each groupwise level's search (VertebraWisePerLevel). */
const std::pair<const char *, bool> kSearchNames[] = { { "joint", false }, { "vertebra", true } };

/** --NAME LIST of words of `names` (its table of word and value), at least
 * one; a usage error names `choices` for a word not in the table and `what`
 * for an empty list. */
template <typename T, size_t N>
std::vector<T>
wordList(const Arguments &   a,
         const std::string & name,
         const std::pair<const char *, T> (&names)[N],
         const std::string & choices,
         const std::string & what)
{
  std::vector<T>    out;
  std::stringstream in(a.Get(name));
  std::string       word;
  while (std::getline(in, word, ','))
  {
    const auto it = std::find_if(std::begin(names), std::end(names), [&](const auto & m) { return word == m.first; });
    if (it == std::end(names))
    {
      throw UsageError("--" + name + " takes " + choices + " per level; got \"" + word + "\"");
    }
    out.push_back(it->second);
  }
  if (out.empty())
  {
    throw UsageError("--" + name + " needs at least one " + what);
  }
  return out;
}

/** The words of `values` in the table `names`, comma-joined. */
template <typename TList, typename T, size_t N>
std::string
joinWords(const TList & values, const std::pair<const char *, T> (&names)[N])
{
  std::string out;
  for (const T v : values)
  {
    const auto it = std::find_if(std::begin(names), std::end(names), [v](const auto & n) { return n.second == v; });
    out += (out.empty() ? "" : ",") + std::string(it->first);
  }
  return out;
}

/** --NAME LIST of measure words (kMeasureNames), at least one. */
std::vector<UltrasoundRigidRegistrationOptions::MeasureType>
measureList(const Arguments & a, const std::string & name)
{
  return wordList(a, name, kMeasureNames, "simulation, simulation-patches, patches or beam-patches", "measure");
}

const char * const kMeasureWords =
  "patches (LC2 of the CT's intensity and gradient magnitude, patch by patch), beam-patches (also the gradient "
  "along the beam), simulation (Gill 2009: global LC2 of the simulated ultrasound) or simulation-patches";
} // namespace

/** The CLI word of a measure, comma-joined for a list. */
std::string
MeasureWords(const std::vector<UltrasoundRigidRegistrationOptions::MeasureType> & measures)
{
  return joinWords(measures, kMeasureNames);
}

std::string
SearchWords(const std::vector<bool> & vertebraWisePerLevel)
{
  return joinWords(vertebraWisePerLevel, kSearchNames);
}

void
ParseUltrasoundRigidMeasures(const Arguments & a, UltrasoundRigidRegistrationOptions & options)
{
  if (a.Has("measure"))
  {
    options.MeasurePerLevel = measureList(a, "measure");
  }
  if (a.Has("patch-mm"))
  {
    options.PatchHalfWidthMM = NumberList(a, "patch-mm", "", 0.5, 100.0);
  }
}

void
ParseUltrasoundGroupwiseMeasures(const Arguments & a, UltrasoundGroupwiseRegistrationOptions & options)
{
  ParseUltrasoundRigidMeasures(a, options.Rigid);
  if (a.Has("soft-tissue"))
  {
    const std::string t = a.Get("soft-tissue");
    if (t != "moves" && t != "fixed" && t != "shell")
    {
      throw UsageError("--soft-tissue must be shell, fixed or moves, not \"" + t + "\"");
    }
    options.SoftTissueBackground = t != "moves";
    options.TissueShellMM = t == "shell" ? options.TissueShellMM : 0.0;
  }
  if (a.Has("gw-step"))
  {
    const double step = a.GetDouble("gw-step", options.InitialSigmaMM);
    if (!(step >= 0.1 && step <= 10.0))
    {
      throw UsageError("--gw-step must be in [0.1, 10]");
    }
    options.InitialSigmaMM = step;
    options.InitialSigmaDegrees = step;
  }
  if (a.Has("gw-sigma-scale"))
  {
    options.SigmaScalePerLevel = NumberList(a, "gw-sigma-scale", "", 0.0, 100.0);
  }
  if (a.Has("tissue-shell-mm"))
  {
    if (a.Get("soft-tissue", "shell") != "shell")
    {
      throw UsageError("--tissue-shell-mm goes with --soft-tissue shell");
    }
    options.TissueShellMM = a.GetDouble("tissue-shell-mm", options.TissueShellMM);
    if (!(options.TissueShellMM >= 0.0 && options.TissueShellMM <= 20.0))
    {
      throw UsageError("--tissue-shell-mm must be in [0, 20]");
    }
  }
  if (a.Has("gw-measure"))
  {
    options.MeasurePerLevel = measureList(a, "gw-measure");
  }
  if (a.Has("gw-patch-mm"))
  {
    options.PatchHalfWidthMM = NumberList(a, "gw-patch-mm", "", 0.5, 100.0);
  }
  options.EchoDepthMM = a.GetDouble("gw-echo-mm", options.EchoDepthMM);
  if (!(options.EchoDepthMM >= 0.0 && options.EchoDepthMM <= 20.0))
  {
    throw UsageError("--gw-echo-mm must be in [0, 20]");
  }
  if (a.Has("gw-search"))
  {
    options.VertebraWisePerLevel = wordList(a, "gw-search", kSearchNames, "joint or vertebra", "search");
  }
  options.ChainedStarts = !a.Has("gw-no-chain");
}

std::vector<OptionSpec>
UltrasoundRigidMeasureOptionSpecs(bool groupwise)
{
  std::vector<OptionSpec> specs = {
    { "measure",
      "LIST",
      std::string("rigid: the similarity of each level, coarse to fine (the last repeats): ") + kMeasureWords,
      false,
      false,
      "beam-patches" },
    { "patch-mm",
      "LIST",
      "rigid: patch half-width (mm) of each level (the last repeats), each in [0.5, 100]",
      false,
      false,
      "8,5" },
  };
  if (groupwise)
  {
    specs.push_back({ "gw-measure",
                      "LIST",
                      std::string("groupwise: the similarity of each groupwise level on the composed CT (the last "
                                  "repeats): ") +
                        kMeasureWords,
                      false,
                      false,
                      "beam-patches" });
    specs.push_back({ "soft-tissue",
                      "M",
                      "groupwise: what moves with each vertebra: its bone and the tissue within --tissue-shell-mm of "
                      "it (shell; the rest stays at the rigid pose), its bone only (fixed) or its whole box (moves)",
                      false,
                      false,
                      "shell" });
    specs.push_back({ "gw-step",
                      "X",
                      "groupwise: CMA-ES initial step of every block, X mm and X degrees (halved on each further "
                      "level), in [0.1, 10]",
                      false,
                      false,
                      "2" });
    specs.push_back({ "gw-sigma-scale",
                      "LIST",
                      "groupwise: the factor of sigma on each groupwise level (the last repeats), each in [0, 100]: by "
                      "default LC2 alone captures, then the springs refine",
                      false,
                      false,
                      "0,1" });
    specs.push_back({ "tissue-shell-mm",
                      "MM",
                      "groupwise: with --soft-tissue shell, the tissue (mm) about each vertebra that moves with it, "
                      "in [0, 20]",
                      false,
                      false,
                      "3" });
    specs.push_back({ "gw-patch-mm",
                      "LIST",
                      "groupwise: patch half-width (mm) of each groupwise level (the last repeats), each in [0.5, 100]",
                      false,
                      false,
                      "5" });
    specs.push_back({ "gw-echo-mm",
                      "MM",
                      "groupwise: the depth of the bone echo the patches model below each surface (the scanner's pulse "
                      "and reverberation; 0: none), in [0, 20]",
                      false,
                      false,
                      "2" });
    specs.push_back({ "gw-search",
                      "LIST",
                      "groupwise: the search of each groupwise level (the last repeats): joint (all vertebrae's "
                      "parameters at once) or vertebra (each vertebra alone in turn, the others held; --gw-runs and "
                      "--gw-evaluations then count per vertebra)",
                      false,
                      false,
                      "vertebra,joint" });
    specs.push_back({ "gw-no-chain",
                      "",
                      "groupwise: on a vertebra-wise level (searched from the middle vertebra outward), start every "
                      "vertebra where it is instead of first trying its inner neighbour's pose (the two moved "
                      "together), which is taken when it scores better",
                      false });
  }
  return specs;
}

UltrasoundRigidRegistrationOptions::OptimizerType
ParseUltrasoundRigidOptimizer(const Arguments & a)
{
  // CMA-ES by default: 5/6 successes against 3/6 for the (1+1)-ES on the full phantom (see Testing/Ultrasound).
  const std::string optimizer = a.Get("optimizer", "cmaes");
  if (optimizer == "cmaes")
  {
    return UltrasoundRigidRegistrationOptions::OptimizerType::CMAES;
  }
  if (optimizer == "one-plus-one")
  {
    return UltrasoundRigidRegistrationOptions::OptimizerType::OnePlusOne;
  }
  throw UsageError("--optimizer must be cmaes or one-plus-one for register-us (its rigid step), not \"" + optimizer +
                   "\"");
}

int
RunRegisterUSGroupwise(const Arguments & a)
{
  const double sigma = sigmaFromArguments(a);
  CheckOutputLocations(a, { "report" });
  auto ct = ReadCTArgument(a);
  if (!a.Has("labels"))
  {
    throw UsageError("--mode groupwise needs --labels (one rigid block per labelled vertebra)");
  }
  auto labels = ReadImage<LabelImageType>(a.Get("labels"), "label map");
  CheckLabelMapMatches(ct, labels);
  auto us = ReadImage<UltrasoundImageType>(a.Get("us"), "ultrasound");
  CheckImageIsUsable(us.GetPointer(), "ultrasound \"" + a.Get("us") + "\"");
  const auto                  beam = ParseBeamDirection(a);
  RigidTransformType::Pointer init;
  if (a.Has("init"))
  {
    init = ReadRigidTransform(a.Get("init"));
  }
  const long seed = a.GetInt("seed", 1);
  if (seed < 0)
  {
    throw UsageError("--seed must be >= 0");
  }
  auto o = DefaultGroupwiseOptions(ParseThreads(a), static_cast<unsigned>(seed), sigma);
  o.Rigid.CheckNeighbouringLevels = !a.Has("no-level-check");
  o.Rigid.Optimizer = ParseUltrasoundRigidOptimizer(a);
  ParseUltrasoundGroupwiseMeasures(a, o);
  if (a.Has("no-depth-check"))
  {
    o.DepthCheckShiftsMM.clear();
  }
  o.Rigid.Progress = TerminalProgress("register-us", "rigid ");
  o.Progress = TerminalProgress("register-us");
  const std::string out = a.Get("out");
  if (FileIsReadable(out) && !FileIsReadable(out + "/."))
  {
    throw UsageError("--out must be a directory for --mode groupwise; \"" + out + "\" is a file");
  }
  const auto result = RegisterUltrasoundGroupwise(ct, us, beam, labels, init, o);
  // Everything is computed: now the files, the folder as a whole, then the report.
  WriteDirectoryAtomic(out, [&](const std::string & folder) {
    WriteTransformAtomic(result.Rigid, folder + "/rigid.tfm");
    result.Vertebrae->WriteTransforms(folder);
  });
  if (a.Has("report"))
  {
    RegistrationReport r;
    r.MetricInitial = result.MetricInitial;
    r.MetricFinal = result.MetricFinal;
    r.Evaluations = static_cast<long>(result.Evaluations);
    r.Seconds = result.Seconds;
    r.Converged = result.Converged;
    r.StopReason = result.StopReason;
    r.History = result.History;
    r.HistoryStageStarts = result.HistoryLevelStarts;
    r.ExtraText["mode"] = "groupwise";
    r.ExtraText["metric"] = "-BCLC2 = -LC2 + sigma E";
    r.Extra["sigma"] = sigma;
    r.Extra["lc2_initial"] = result.LC2Initial;
    r.Extra["lc2_final"] = result.LC2Final;
    r.Extra["energy_initial"] = result.EnergyInitial;
    r.Extra["energy_final"] = result.EnergyFinal;
    r.Extra["rigid_seconds"] = result.RigidSeconds;
    r.Extra["groupwise_seconds"] = result.GroupwiseSeconds;
    r.Extra["vertebrae"] = result.Vertebrae->GetNumberOfBlocks();
    r.Extra["depth_shift_mm"] = result.DepthShiftMM;
    r.Extra["vertebrae_chained"] = result.VertebraeChained.size();
    WriteReportJSON(a.Get("report"), r);
  }
  std::ostringstream msg;
  msg << "wrote " << out << "/rigid.tfm and " << result.Vertebrae->GetNumberOfBlocks()
      << " vertebra_<label>.tfm (-BCLC2 " << result.MetricInitial << " -> " << result.MetricFinal << ", LC2 "
      << result.LC2Final << ", E " << result.EnergyFinal << ", " << result.Evaluations << " evaluations, "
      << FormatNumber(result.Seconds, 3) << " s)";
  PrintStatus("register-us", msg.str());
  return 0;
}
} // namespace spinereg
