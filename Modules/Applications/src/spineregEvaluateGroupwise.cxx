/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
// spinereg evaluate groupwise: random global starts, rigid alone and
// groupwise (BCLC2) for several sigma from the same rigid result, per
// vertebra TRE tables (Gill 2009, ch. 4).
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
/** A whole number in [lo, hi]; otherwise a usage error "--NAME must be in [lo, hi]" + note. */
long
intInRange(const Arguments &   a,
           const std::string & name,
           long                fallback,
           long                lo,
           long                hi,
           const std::string & note = "")
{
  const long v = a.GetInt(name, fallback);
  if (v < lo || v > hi)
  {
    throw UsageError("--" + name + " must be in [" + std::to_string(lo) + ", " + std::to_string(hi) + "]" + note);
  }
  return v;
}

std::vector<unsigned int>
unsignedList(const Arguments & a, const std::string & name, const std::string & fallback, double lo, double hi)
{
  std::vector<unsigned int> out;
  for (double v : NumberList(a, name, fallback, lo, hi))
  {
    if (v != std::floor(v))
    {
      throw UsageError("--" + name + " takes whole numbers; got " + FormatNumber(v, 6));
    }
    out.push_back(static_cast<unsigned int>(v));
  }
  return out;
}

std::string
joinList(const std::vector<unsigned int> & v)
{
  std::string s;
  for (auto x : v)
  {
    s += (s.empty() ? "" : ",") + std::to_string(x);
  }
  return s;
}

std::string
joinList(const std::vector<double> & v)
{
  std::string s;
  for (auto x : v)
  {
    s += (s.empty() ? "" : ",") + FormatNumber(x, 3);
  }
  return s;
}

/** --rest-pose: ct (the default, as the library's) or axial-distance (the thesis'). */
BiomechanicalConstraintTerm::RestPoseEnum
restPoseFromArguments(const Arguments & a)
{
  const std::string r = a.Get("rest-pose", "ct");
  if (r == "ct")
  {
    return BiomechanicalConstraintTerm::RestPoseEnum::CT;
  }
  if (r == "axial-distance")
  {
    return BiomechanicalConstraintTerm::RestPoseEnum::AxialDistance;
  }
  throw UsageError("--rest-pose must be ct or axial-distance, not \"" + r + "\"");
}

/** E (default stiffness) of per-vertebra poses (world -> CT, by label) with the centroids of
 * `infos`, the springs resting in `restShape`'s shape (by label; empty: the CT's). */
double
energyOfPoses(const std::vector<LabelInfo> &                     infos,
              const std::map<int, RigidTransformType::Pointer> & poses,
              BiomechanicalConstraintTerm::RestPoseEnum          rest,
              const std::map<int, RigidTransformType::Pointer> & restShape)
{
  std::vector<int>                                    ls;
  std::vector<RigidTransformType::Pointer>            ts;
  std::vector<BiomechanicalConstraintTerm::PointType> centers;
  for (const auto & info : infos)
  {
    ls.push_back(info.Label);
    ts.push_back(poses.at(info.Label));
    centers.push_back(info.Centroid);
  }
  auto p = VertebraRigidParameterization::New();
  p->SetBlocks(ls, ts);
  auto term = BiomechanicalConstraintTerm::New();
  term->SetParameterization(p);
  term->SetCenters(centers);
  term->SetRestPose(rest);
  term->SetRestShapeTransforms(RestShapeInBlockOrder(infos, restShape));
  term->Initialize();
  return term->GetValue();
}

/** --levels FIRST[-LAST] (vertebra names of the case, e.g. L2-L4), or without it the range of
 * the case's us_levels (the vertebrae its ultrasound covers): the case keeps only those
 * vertebrae's labels (the others' voxels become unlabelled tissue, which moves with the soft
 * tissue); every vertebra when neither is given. */
void
restrictCaseToLevels(const Arguments & a, EvaluationCase & c)
{
  long lo = 0, hi = static_cast<long>(c.Info.size()) - 1;
  if (a.Has("levels"))
  {
    const std::string text = a.Get("levels");
    const auto        dash = text.find('-');
    const std::string first = text.substr(0, dash), last = dash == std::string::npos ? first : text.substr(dash + 1);
    auto              find = [&](const std::string & name) {
      for (size_t v = 0; v < c.Info.size(); ++v)
      {
        if (VertebraName(c.Info[v].Label, c.Info) == name)
        {
          return static_cast<long>(v);
        }
      }
      throw UsageError("--levels: the case has no vertebra \"" + name + "\" (say e.g. L2-L4)");
    };
    lo = find(first);
    hi = find(last);
    if (lo > hi)
    {
      throw UsageError("--levels must go from the upper to the lower vertebra (e.g. L2-L4), not \"" + text + "\"");
    }
  }
  else if (!c.Truth.ScoredLabels.empty())
  {
    // The vertebrae the case's ultrasound covers (its us_levels): the others are unobservable.
    const auto [mn, mx] = std::minmax_element(c.Truth.ScoredLabels.begin(), c.Truth.ScoredLabels.end());
    lo = static_cast<long>(c.Info.size());
    hi = -1;
    for (size_t v = 0; v < c.Info.size(); ++v)
    {
      if (c.Info[v].Label >= *mn && c.Info[v].Label <= *mx)
      {
        lo = std::min(lo, static_cast<long>(v));
        hi = std::max(hi, static_cast<long>(v));
      }
    }
    if (lo > hi)
    {
      throw std::runtime_error("the case's us_levels name no labelled vertebra");
    }
  }
  else
  {
    return;
  }
  std::vector<LabelInfo> kept(c.Info.begin() + lo, c.Info.begin() + hi + 1);
  const int              lowLabel = kept.front().Label, highLabel = kept.back().Label;
  auto                   labels = LabelImageType::New();
  labels->CopyInformation(c.Labels);
  labels->SetRegions(c.Labels->GetLargestPossibleRegion());
  labels->Allocate();
  const size_t n = c.Labels->GetLargestPossibleRegion().GetNumberOfPixels();
  const auto * in = c.Labels->GetBufferPointer();
  auto *       out = labels->GetBufferPointer();
  for (size_t v = 0; v < n; ++v)
  {
    out[v] = (in[v] >= lowLabel && in[v] <= highLabel) ? in[v] : 0;
  }
  c.Labels = labels;
  c.Info = kept;
  for (auto it = c.Truth.Vertebrae.begin(); it != c.Truth.Vertebrae.end();)
  {
    it = (it->first >= lowLabel && it->first <= highLabel) ? std::next(it) : c.Truth.Vertebrae.erase(it);
  }
}

} // namespace

int
RunEvaluateGroupwise(const Arguments & a)
{
  const std::string dir = a.Get("data");
  const auto [trials, seed, rangeMM, rangeDeg] = ParseEvaluationProtocol(a);
  const unsigned    threads = ParseThreads(a);
  const std::string protocol = a.Get("protocol", "case");
  if (protocol != "case" && protocol != "thesis")
  {
    throw UsageError("--protocol must be case or thesis, not \"" + protocol + "\"");
  }
  const bool thesis = protocol == "thesis";
  if (!thesis && (a.Has("write-perturbed") || a.Has("perturb-mm") || a.Has("perturb-deg") || a.Has("rest-shape") ||
                  a.Has("curve-change") || a.Has("curve-jitter")))
  {
    throw UsageError("--write-perturbed, --perturb-mm, --perturb-deg, --curve-change, --curve-jitter and --rest-shape "
                     "need --protocol thesis");
  }
  // Thesis: the springs rest in the shape of the CT that is registered (ct, the perturbed CT's: what a user
  // has) or, for comparison only, in the shape before the perturbation (oracle: the answer).
  const std::string restShapeName = a.Get("rest-shape", "ct");
  if (restShapeName != "ct" && restShapeName != "oracle")
  {
    throw UsageError("--rest-shape must be ct or oracle, not \"" + restShapeName + "\"");
  }
  const bool   restOracle = thesis && restShapeName == "oracle";
  const double curveChange = a.GetDouble("curve-change", 0.0);
  const double curveJitter = a.GetDouble("curve-jitter", 2.0);
  if (!(curveChange >= 0.0 && curveChange <= 60.0) || !(curveJitter >= 0.0 && curveJitter <= 10.0))
  {
    throw UsageError("--curve-change must be in [0, 60] and --curve-jitter in [0, 10] degrees");
  }
  // With a curvature change the vertebrae do not also jump, unless asked.
  const double perturbMM = a.GetDouble("perturb-mm", curveChange > 0.0 ? 0.0 : 5.0);
  const double perturbDeg = a.GetDouble("perturb-deg", curveChange > 0.0 ? 0.0 : 5.0);
  if (!(perturbMM >= 0.0 && perturbMM <= 30.0) || !(perturbDeg >= 0.0 && perturbDeg <= 30.0))
  {
    throw UsageError("--perturb-mm and --perturb-deg must be in [0, 30]");
  }
  const auto        restPose = restPoseFromArguments(a);
  const std::string restName = restPose == BiomechanicalConstraintTerm::RestPoseEnum::CT ? "ct" : "axial-distance";
  auto              c = LoadEvaluationCase(dir);
  restrictCaseToLevels(a, c);
  auto us = ReadImage<UltrasoundImageType>(dir + "/us.nii.gz", "ultrasound");
  CheckImageIsUsable(us.GetPointer(), "ultrasound \"" + dir + "/us.nii.gz\"");
  const auto beam = ReadCaseBeamDirection(dir);
  // The rows' settings (defaults: the library's, the levels from the ultrasound's spacing;
  // only what the user passes is range-checked).
  const UltrasoundGroupwiseRegistrationOptions defaults;
  const std::vector<double>                    sigmas = NumberList(a, "sigmas", "0,1,4", 0.0, 1000.0);
  const std::vector<unsigned int> rigidShrinks = a.Has("rigid-shrink") ? unsignedList(a, "rigid-shrink", "", 1, 16)
                                                 : defaults.RigidLevelSpacingMM.empty()
                                                   ? defaults.Rigid.ShrinkFactors
                                                   : ShrinkFactorsForSpacing(defaults.RigidLevelSpacingMM, us);
  const std::vector<unsigned int> shrinks = a.Has("gw-shrink") ? unsignedList(a, "gw-shrink", "", 1, 16)
                                            : defaults.ShrinkFactors.empty()
                                              ? ShrinkFactorsForSpacing(defaults.LevelSpacingMM, us)
                                              : defaults.ShrinkFactors;
  const std::vector<unsigned int> budgets =
    unsignedList(a, "gw-evaluations", joinList(defaults.EvaluationsPerLevel), 10, 1e7);
  const long restarts = intInRange(a, "gw-restarts", static_cast<long>(defaults.NumberOfRestarts), 0, 10);
  const std::vector<unsigned int> runs = unsignedList(a, "gw-runs", joinList(defaults.RunsPerLevel), 1, 10);
  const bool                      levelCheck = !a.Has("no-level-check");
  const bool                      depthCheck = !a.Has("no-depth-check");
  // Every row's settings, parsed once; each trial and row sets its seed and sigma.
  auto rows = DefaultGroupwiseOptions(threads, 0, 0.0);
  ParseUltrasoundGroupwiseMeasures(a, rows);
  rows.Rigid.CouplingGel = false; // gelCT has it, as in RegisterUltrasoundGroupwise
  rows.Rigid.ShrinkFactors = rigidShrinks;
  rows.Rigid.CheckNeighbouringLevels = levelCheck;
  rows.RigidInitialization = false; // the groupwise rows start from the rigid row's result
  rows.CouplingGel = false;         // gelCT has it
  rows.ShrinkFactors = shrinks;
  rows.EvaluationsPerLevel = budgets;
  rows.NumberOfRestarts = static_cast<unsigned>(restarts);
  rows.RunsPerLevel = runs;
  if (!depthCheck)
  {
    rows.DepthCheckShiftsMM.clear();
  }
  rows.RestPose = restPose;
  const auto & gwMeasures = rows; // the measures of the rows, for the report
  std::string  caseInfo;
  {
    std::istringstream is(c.Truth.InfoJSON);
    nlohmann::json     info;
    try
    {
      is >> info;
      std::ostringstream os;
      // Only what the case says about itself (a case of another simulator may say nothing).
      if (info.contains("perturb_mm"))
      {
        os << "perturbation +-" << info.value("perturb_mm", 0.0) << " mm / +-" << info.value("perturb_deg", 0.0)
           << " deg per vertebra";
      }
      if (info.contains("curvature_deg"))
      {
        os << (os.tellp() > 0 ? ", " : "") << "lordosis " << info.value("curvature_deg", 0.0) << " deg";
      }
      if (info.contains("curvature_change_deg"))
      {
        os << (os.tellp() > 0 ? ", " : "") << "curvature change " << info["curvature_change_deg"].get<double>()
           << " deg";
      }
      if (os.tellp() == 0)
      {
        os << "no description in its truth";
      }
      caseInfo = os.str();
    }
    catch (const std::exception &)
    {
      caseInfo = "(no case description)";
    }
  }

  // Random global starts about the spine's centre (the truth's global pose).
  itk::Point<double, 3> centreCT;
  centreCT.Fill(0.0);
  for (const auto & info : c.Info)
  {
    for (unsigned d = 0; d < 3; ++d)
    {
      centreCT[d] += info.Centroid[d] / c.Info.size();
    }
  }
  const auto centreWorld = InvertRigid(c.Truth.Global)->TransformPoint(centreCT);

  // The CT through coupling gel once, for the rigid row and every groupwise row
  // (RegisterUltrasoundGroupwise does the same with its default CouplingGel);
  // the thesis protocol perturbs the vertebrae of this gel CT.
  const UltrasoundGroupwiseRegistrationOptions gelOptions;
  const auto gelCT = ReplaceOutsideAirWithCouplingGel(c.CT, gelOptions.AirThresholdHU, gelOptions.CouplingGelHU);

  const size_t             nv = c.Info.size();
  const size_t             nrows = 1 + sigmas.size();
  std::vector<std::string> rowNames = { thesis ? "rigid only (perturbed spine)" : "rigid only" };
  for (double s : sigmas)
  {
    rowNames.push_back("groupwise, sigma = " + FormatNumber(s, 2));
  }
  // tre[row][trial][vertebra], seconds[row][trial], energy[row][trial] (groupwise rows: E at the result)
  std::vector<std::vector<std::vector<double>>> tre(nrows);
  std::vector<std::vector<double>>              seconds(nrows);
  std::vector<std::vector<double>>              energy(nrows);
  std::vector<std::vector<double>>              lc2(nrows);
  std::vector<std::vector<double>>              depthShift(nrows);  // the groupwise depth check, per trial (mm)
  std::vector<std::vector<std::vector<int>>>    keptAtRigid(nrows); // labels the groupwise rows kept at the rigid pose
  std::vector<std::vector<std::vector<int>>> chained(nrows); // labels the groupwise rows started at a neighbour's pose
  std::vector<std::vector<double>>           evaluations(nrows); // metric evaluations (groupwise rows: CMA-ES)
  std::vector<double>                        initialTRE;
  std::vector<int>                           rigidLevelShift; // the rigid step's wrong-level check, per trial
  // E at the true per-vertebra poses under each rest definition (cases with per-vertebra truth).
  std::vector<double>  truthEnergyCT, truthEnergyAxial;
  RandomStartGenerator starts(static_cast<unsigned>(seed), rangeMM, rangeDeg);
  // The thesis' per-vertebra perturbations: their own stream, so the global starts are the case protocol's.
  std::mt19937                           perturbRng(static_cast<unsigned>(seed) * 2654435761u + 97u);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  ProgressPrinter::Pointer               progress = ProgressPrinter::New();
  progress->SetStage("evaluate groupwise", std::to_string(trials) + " trials x " + std::to_string(nrows) + " methods");
  for (long t = 0; t < trials; ++t)
  {
    auto start = starts.NextStart(c.Truth.Global, centreWorld);
    // What this trial registers: the case itself, or (thesis) its CT with each vertebra v moved by P_v
    // (perturbed CT -> CT, about v's centroid): v's truth becomes P_v^-1 o truth, and its TRE corners
    // P_v^-1 of the natural corners (the same anatomical points in the world).
    EvaluationCase                             perturbed;
    const EvaluationCase *                     cur = &c;
    std::map<int, RigidTransformType::Pointer> restShape; // the springs' resting spine (by label; empty: the CT's)
    const CTImageType *                        ct = gelCT;
    if (thesis)
    {
      std::vector<int>                         ls;
      std::vector<RigidTransformType::Pointer> ps;
      // The curvature change (rotations about the joints, either sense), then each vertebra's own jump.
      std::vector<RigidTransformType::Pointer> bend;
      if (curveChange > 0.0)
      {
        std::vector<RigidTransformType::InputPointType> centres;
        for (const auto & info : c.Info)
        {
          centres.push_back(info.Centroid);
        }
        const double sense = u(perturbRng) < 0.0 ? -1.0 : 1.0;
        bend = MakeCurvatureChange(centres, sense * curveChange, curveJitter, perturbRng);
      }
      for (size_t v = 0; v < nv; ++v)
      {
        const auto & info = c.Info[v];
        const double r = perturbDeg * M_PI / 180.0;
        const double ax = u(perturbRng) * r, ay = u(perturbRng) * r, az = u(perturbRng) * r;
        const double tx = u(perturbRng) * perturbMM, ty = u(perturbRng) * perturbMM, tz = u(perturbRng) * perturbMM;
        ls.push_back(info.Label);
        auto p = MakeRigidTransform(info.Centroid, ax, ay, az, tx, ty, tz);
        // P_v (perturbed CT -> CT): the vertebra was bent by m_v, so m_v^-1 first.
        ps.push_back(bend.empty() ? p : ComposeRigid(p, InvertRigid(bend[v])));
      }
      auto blocks = VertebraRigidParameterization::New();
      blocks->SetBlocks(ls, ps);
      auto spine = PerturbVertebraeOnCTGrid(gelCT, c.Labels, blocks, threads);
      perturbed.CT = spine.CT;
      perturbed.Labels = spine.Labels;
      perturbed.Truth = c.Truth;
      perturbed.Info = ComputeLabelInfo(perturbed.Labels);
      if (perturbed.Info.size() != nv)
      {
        itkGenericExceptionMacro(<< "--protocol thesis: a perturbed vertebra left the CT grid (trial " << t << ")");
      }
      for (size_t v = 0; v < nv; ++v)
      {
        const auto * p = blocks->GetTransform(blocks->GetBlockOfLabel(c.Info[v].Label));
        const auto   it = c.Truth.Vertebrae.find(c.Info[v].Label);
        const auto * truth = it != c.Truth.Vertebrae.end() ? it->second.GetPointer() : c.Truth.Global.GetPointer();
        perturbed.Truth.Vertebrae[c.Info[v].Label] = PerturbedVertebraPose(truth, p);
        if (restOracle)
        {
          // P_v maps the perturbed CT's vertebra back to the natural CT's.
          restShape[c.Info[v].Label] = ToRigidTransform(p, p->GetCenter());
        }
        auto inverse = InvertRigid(p);
        perturbed.Info[v].Corners.clear();
        for (const auto & corner : c.Info[v].Corners)
        {
          perturbed.Info[v].Corners.push_back(inverse->TransformPoint(corner));
        }
      }
      cur = &perturbed;
      ct = perturbed.CT;
      if (t == 0 && a.Has("write-perturbed"))
      {
        // The first start's perturbed spine as a case (CT with its coupling gel, labels,
        // per-vertebra truth; the ultrasound files copied) for spinereg_gw_scan.
        std::ifstream      in(dir + "/us.json");
        std::ostringstream text;
        text << in.rdbuf();
        if (!in || text.str().empty())
        {
          throw std::runtime_error("--write-perturbed: cannot read \"" + dir + "/us.json\"");
        }
        WriteDirectoryAtomic(a.Get("write-perturbed"), [&](const std::string & out) {
          WriteImageAtomic(perturbed.CT.GetPointer(), out + "/ct.nii.gz");
          WriteImageAtomic(perturbed.Labels.GetPointer(), out + "/labels.nii.gz");
          WriteCaseTruth(out + "/truth.json", perturbed.Truth);
          WriteImageAtomic(us.GetPointer(), out + "/us.nii.gz");
          WriteTextFileAtomic(out + "/us.json", text.str());
        });
      }
    }
    if (!cur->Truth.Vertebrae.empty())
    {
      truthEnergyCT.push_back(
        energyOfPoses(cur->Info, cur->Truth.Vertebrae, BiomechanicalConstraintTerm::RestPoseEnum::CT, restShape));
      truthEnergyAxial.push_back(energyOfPoses(
        cur->Info, cur->Truth.Vertebrae, BiomechanicalConstraintTerm::RestPoseEnum::AxialDistance, restShape));
    }
    initialTRE.push_back(Mean(VertebraTREs(*cur, start, {})));
    const unsigned trialSeed = static_cast<unsigned>(seed + t + 1);
    // Rigid (the shared initialisation of every groupwise row).
    auto og = rows;
    og.Seed = trialSeed;
    og.Rigid.Seed = trialSeed;
    og.RestShape = restShape;
    const auto rigid = RegisterUltrasoundRigid(ct, us, beam, cur->Labels, start, og.Rigid);
    tre[0].push_back(VertebraTREs(*cur, rigid.Transform, {}));
    seconds[0].push_back(rigid.Seconds);
    rigidLevelShift.push_back(rigid.LevelShift);
    evaluations[0].push_back(static_cast<double>(rigid.Evaluations));
    for (size_t s = 0; s < sigmas.size(); ++s)
    {
      og.Sigma = sigmas[s];
      const auto          r = RegisterUltrasoundGroupwise(ct, us, beam, cur->Labels, rigid.Transform, og);
      std::vector<double> e;
      for (const auto & info : cur->Info)
      {
        const int b = r.Vertebrae->GetBlockOfLabel(info.Label);
        e.push_back(VertebraTREs(*cur, r.Vertebrae->GetTransform(static_cast<unsigned>(b)), { info.Label }).at(0));
      }
      tre[1 + s].push_back(e);
      seconds[1 + s].push_back(rigid.Seconds + r.GroupwiseSeconds);
      energy[1 + s].push_back(r.EnergyFinal);
      lc2[1 + s].push_back(r.LC2Final);
      depthShift[1 + s].push_back(r.DepthShiftMM);
      keptAtRigid[1 + s].push_back(r.VertebraeKeptAtRigid);
      chained[1 + s].push_back(r.VertebraeChained);
      evaluations[1 + s].push_back(static_cast<double>(r.Evaluations));
    }
    progress->Report(double(t + 1) / trials);
  }
  progress->Done();

  std::ostringstream md;
  nlohmann::json     j;
  md << "# spinereg evaluate groupwise\n\n"
     << "Case `" << dir << "` (" << caseInfo << "); " << trials << " starts, uniform +-" << rangeMM << " mm / +-"
     << rangeDeg << " deg about the spine's centre, seed " << seed;
  if (thesis)
  {
    md << "; thesis protocol: per start, ";
    if (curveChange > 0.0)
    {
      md << "the CT's curvature changed by " << curveChange
         << " deg of flexion or extension about the joints (+-25 % per joint; bending and twist +-" << curveJitter
         << " deg per joint)" << (perturbMM > 0.0 || perturbDeg > 0.0 ? ", then " : "");
    }
    if (perturbMM > 0.0 || perturbDeg > 0.0)
    {
      md << "each CT vertebra moved by its own uniform +-" << perturbMM << " mm / +-" << perturbDeg
         << " deg about its centroid";
    }
    md << ", and the perturbed CT registered to this case's ultrasound";
  }
  md << "; success = every vertebra's TRE < 3 mm (RMS over its bounding-box corners). Groupwise rows start from "
        "the rigid row's result; their time includes it. Groupwise levels: shrink "
     << joinList(shrinks) << ", CMA-ES evaluations " << joinList(budgets) << " (IPOP restarts " << restarts << ", runs "
     << joinList(runs) << "), search " << SearchWords(gwMeasures.VertebraWisePerLevel) << ", "
     << "measure " << MeasureWords(gwMeasures.MeasurePerLevel) << " (patch half-width "
     << joinList(gwMeasures.PatchHalfWidthMM) << " mm), rigid measure "
     << MeasureWords(gwMeasures.Rigid.MeasurePerLevel) << " (" << joinList(gwMeasures.Rigid.PatchHalfWidthMM)
     << " mm), soft tissue "
     << (!gwMeasures.SoftTissueBackground
           ? std::string("moving with each vertebra's box")
           : "fixed at the rigid pose but within " + FormatNumber(gwMeasures.TissueShellMM, 2) + " mm of each vertebra")
     << ", springs' rest pose " << restName
     << (thesis ? std::string(restOracle ? " in the ORACLE shape (the CT before the perturbation: the answer)"
                                         : " in the registered (perturbed) CT's shape")
                : std::string())
     << ", vertebrae " << VertebraName(c.Info.front().Label, c.Info) << "-" << VertebraName(c.Info.back().Label, c.Info)
     << ".\n\n";
  if (!truthEnergyCT.empty())
  {
    md << "E at the true per-vertebra poses, mean (std): rest pose ct " << FormatNumber(Mean(truthEnergyCT), 4) << " ("
       << FormatNumber(StandardDeviation(truthEnergyCT), 4) << "), axial-distance "
       << FormatNumber(Mean(truthEnergyAxial), 4) << " (" << FormatNumber(StandardDeviation(truthEnergyAxial), 4)
       << ").\n\n";
  }
  md << "Initial TRE mean (std): " << FormatNumber(Mean(initialTRE), 2) << " ("
     << FormatNumber(StandardDeviation(initialTRE), 2) << ") mm.\n\n| method |";
  for (const auto & info : c.Info)
  {
    md << " " << VertebraName(info.Label, c.Info) << " TRE mm (std), successful |";
  }
  md << " overall TRE mm (std), all | success | time s (std) |\n|---|";
  for (size_t v = 0; v < nv; ++v)
  {
    md << "---|";
  }
  md << "---|---|---|\n";
  j["data"] = dir;
  j["case"] = caseInfo;
  j["trials"] = trials;
  j["seed"] = seed;
  j["range_mm"] = rangeMM;
  j["range_deg"] = rangeDeg;
  j["rigid_shrink"] = rigidShrinks;
  j["gw_shrink"] = shrinks;
  j["gw_evaluations"] = budgets;
  j["gw_restarts"] = restarts;
  j["gw_runs"] = runs;
  j["gw_search"] = SearchWords(gwMeasures.VertebraWisePerLevel);
  j["gw_depth_check"] = depthCheck;
  j["gw_measure"] = MeasureWords(gwMeasures.MeasurePerLevel);
  j["soft_tissue"] = !gwMeasures.SoftTissueBackground ? "moves" : gwMeasures.TissueShellMM > 0.0 ? "shell" : "fixed";
  j["tissue_shell_mm"] = gwMeasures.SoftTissueBackground ? gwMeasures.TissueShellMM : 0.0;
  j["gw_patch_mm"] = gwMeasures.PatchHalfWidthMM;
  j["rigid_measure"] = MeasureWords(gwMeasures.Rigid.MeasurePerLevel);
  j["rigid_patch_mm"] = gwMeasures.Rigid.PatchHalfWidthMM;
  j["initial_tre_mean"] = Mean(initialTRE);
  j["protocol"] = protocol;
  if (thesis)
  {
    j["perturb_mm"] = perturbMM;
    j["perturb_deg"] = perturbDeg;
    j["curve_change_deg"] = curveChange;
    j["curve_jitter_deg"] = curveJitter;
  }
  j["rest_pose"] = restName;
  if (thesis)
  {
    j["rest_shape"] = restOracle ? "oracle" : "ct";
  }
  j["levels"] = VertebraName(c.Info.front().Label, c.Info) + "-" + VertebraName(c.Info.back().Label, c.Info);
  if (!truthEnergyCT.empty())
  {
    j["truth_energy_ct"] = truthEnergyCT;
    j["truth_energy_axial_distance"] = truthEnergyAxial;
  }
  for (size_t row = 0; row < nrows; ++row)
  {
    size_t                           successes = 0;
    std::vector<double>              overall;
    std::vector<std::vector<double>> okPer(nv);
    for (const auto & e : tre[row])
    {
      bool ok = true;
      for (double x : e)
      {
        ok = ok && x < 3.0;
      }
      successes += ok ? 1 : 0;
      overall.push_back(Mean(e));
      for (size_t v = 0; v < nv; ++v)
      {
        if (ok)
        {
          okPer[v].push_back(e[v]);
        }
      }
    }
    md << "| " << rowNames[row] << " |";
    nlohmann::json jr;
    jr["method"] = rowNames[row];
    for (size_t v = 0; v < nv; ++v)
    {
      md << " "
         << (okPer[v].empty()
               ? std::string("-")
               : FormatNumber(Mean(okPer[v]), 2) + " (" + FormatNumber(StandardDeviation(okPer[v]), 2) + ")")
         << " |";
      jr["vertebrae"][VertebraName(c.Info[v].Label, c.Info)] = {
        { "tre_mean_successful", Mean(okPer[v]) }, { "tre_std_successful", StandardDeviation(okPer[v]) }
      };
    }
    md << " " << FormatNumber(Mean(overall), 2) << " (" << FormatNumber(StandardDeviation(overall), 2) << ") | "
       << FormatNumber(100.0 * successes / trials, 1) << " % (" << successes << "/" << trials << ") | "
       << FormatNumber(Mean(seconds[row]), 2) << " (" << FormatNumber(StandardDeviation(seconds[row]), 2) << ") |\n";
    jr["success_rate"] = double(successes) / trials;
    jr["overall_tre_mean"] = Mean(overall);
    jr["overall_tre_std"] = StandardDeviation(overall);
    jr["seconds_mean"] = Mean(seconds[row]);
    if (row > 0)
    {
      jr["energy_final_mean"] = Mean(energy[row]);
      jr["trial_energy_final"] = energy[row];
      jr["trial_lc2_final"] = lc2[row];
      jr["trial_depth_shift_mm"] = depthShift[row];
      jr["trial_kept_at_rigid"] = keptAtRigid[row];
      jr["trial_chained"] = chained[row];
    }
    else
    {
      jr["trial_level_shift"] = rigidLevelShift;
    }
    jr["trial_evaluations"] = evaluations[row];
    jr["trial_tre"] = tre[row];
    jr["trial_seconds"] = seconds[row];
    j["rows"].push_back(jr);
  }
  md << "\nMean E at the groupwise results (rest pose " << restName << "):";
  for (size_t s = 0; s < sigmas.size(); ++s)
  {
    md << (s ? "," : "") << " sigma " << FormatNumber(sigmas[s], 2) << ": " << FormatNumber(Mean(energy[1 + s]), 4);
  }
  md << ".\n";
  md << "Groupwise depth check: ";
  if (depthCheck)
  {
    for (size_t s = 0; s < sigmas.size(); ++s)
    {
      const auto & d = depthShift[1 + s];
      md << (s ? ", " : "") << "sigma " << FormatNumber(sigmas[s], 2) << ": the spine moved on "
         << std::count_if(d.begin(), d.end(), [](double shift) { return shift != 0.0; }) << " of " << trials
         << " starts";
    }
  }
  else
  {
    md << "off";
  }
  md << ".\n";
  md << "Chained starts (a vertebra started at its inner neighbour's pose): ";
  for (size_t s = 0; s < sigmas.size(); ++s)
  {
    size_t n = 0;
    for (const auto & labels : chained[1 + s])
    {
      n += labels.size();
    }
    md << (s ? ", " : "") << "sigma " << FormatNumber(sigmas[s], 2) << ": " << n << " vertebrae over " << trials
       << " starts";
  }
  md << ".\n";
  md << "Rigid step's wrong-level check: "
     << (levelCheck ? "another level taken on " +
                        std::to_string(std::count_if(
                          rigidLevelShift.begin(), rigidLevelShift.end(), [](int shift) { return shift != 0; })) +
                        " of " + std::to_string(trials) + " starts"
                    : std::string("off"))
     << ".\n";
  WriteEvaluationResults(a, md.str(), j.dump(2) + "\n");
  return 0;
}
} // namespace spinereg
