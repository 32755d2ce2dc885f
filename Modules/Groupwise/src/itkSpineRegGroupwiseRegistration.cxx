/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkSpineRegGroupwiseRegistration.h"

#include "itkBCLC2Metric.h"
#include "itkCMAEvolutionStrategyOptimizerv4.h"
#include "itkParameterSubsetMetric.h"
#include "itkSpineRegIO.h"
#include "itkSpineRegLabelUtilities.h"
#include "itkSpineRegRigidPose.h"
#include "itkThreadPoolPopulationEvaluator.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <sstream>
#include <vector>

namespace itk
{
namespace spinereg
{
std::vector<unsigned int>
ShrinkFactorsForSpacing(const std::vector<double> & spacingMM, const UltrasoundImageType * us)
{
  if (!us)
  {
    itkGenericExceptionMacro(<< "ShrinkFactorsForSpacing: no ultrasound volume");
  }
  if (spacingMM.empty())
  {
    itkGenericExceptionMacro(<< "ShrinkFactorsForSpacing: no level spacing");
  }
  const auto   sp = us->GetSpacing();
  const double s = std::min({ sp[0], sp[1], sp[2] });
  if (!(s > 0.0) || !std::isfinite(s))
  {
    itkGenericExceptionMacro(<< "ShrinkFactorsForSpacing: the ultrasound spacing must be positive");
  }
  std::vector<unsigned int> out;
  for (double mm : spacingMM)
  {
    if (!(mm > 0.0) || !std::isfinite(mm))
    {
      itkGenericExceptionMacro(<< "ShrinkFactorsForSpacing: level spacings must be finite and positive; got " << mm);
    }
    out.push_back(static_cast<unsigned int>(std::clamp(std::round(mm / s), 1.0, 1e6))); // no overflow in the cast
  }
  return out;
}

std::vector<RigidTransformType::ConstPointer>
RestShapeInBlockOrder(const std::vector<LabelInfo> &                     infos,
                      const std::map<int, RigidTransformType::Pointer> & restShape)
{
  std::vector<RigidTransformType::ConstPointer> out;
  if (restShape.empty())
  {
    return out;
  }
  for (const auto & i : infos)
  {
    const auto it = restShape.find(i.Label);
    if (it == restShape.end() || !it->second)
    {
      itkGenericExceptionMacro(<< "groupwise registration: RestShape has no transform for vertebra "
                               << VertebraName(i.Label));
    }
    out.emplace_back(it->second.GetPointer());
  }
  if (out.size() != restShape.size())
  {
    itkGenericExceptionMacro(<< "groupwise registration: RestShape has " << restShape.size() << " transforms for "
                             << infos.size() << " vertebrae");
  }
  return out;
}

UltrasoundGroupwiseRegistrationResult
RegisterUltrasoundGroupwise(const CTImageType *                            ct,
                            const UltrasoundImageType *                    us,
                            const Vector<double, 3> &                      beamDirection,
                            const LabelImageType *                         labels,
                            const RigidTransformType *                     init,
                            const UltrasoundGroupwiseRegistrationOptions & options)
{
  const auto t0 = std::chrono::steady_clock::now();
  if (!ct || !us)
  {
    itkGenericExceptionMacro(<< "groupwise registration: the CT and the ultrasound volume are required");
  }
  if (!labels)
  {
    itkGenericExceptionMacro(<< "groupwise registration needs the CT's vertebra label map (--labels)");
  }
  const std::vector<unsigned int> shrinkFactors = !options.ShrinkFactors.empty() || options.LevelSpacingMM.empty()
                                                    ? options.ShrinkFactors
                                                    : ShrinkFactorsForSpacing(options.LevelSpacingMM, us);
  if (shrinkFactors.empty())
  {
    itkGenericExceptionMacro(<< "groupwise registration: no resolution level (ShrinkFactors and LevelSpacingMM empty)");
  }
  if (!(options.Sigma >= 0.0) || !std::isfinite(options.Sigma))
  {
    itkGenericExceptionMacro(<< "groupwise registration: sigma must be finite and >= 0; got " << options.Sigma);
  }
  if (!(options.TissueShellMM >= 0.0) || !std::isfinite(options.TissueShellMM))
  {
    itkGenericExceptionMacro(<< "groupwise registration: the tissue shell must be finite and >= 0; got "
                             << options.TissueShellMM);
  }
  for (const double f : options.SigmaScalePerLevel)
  {
    if (!(f >= 0.0) || !std::isfinite(f))
    {
      itkGenericExceptionMacro(<< "groupwise registration: sigma scales must be finite and >= 0; got " << f);
    }
  }
  for (const double w : options.PatchHalfWidthMM)
  {
    if (!(w > 0.0) || !std::isfinite(w))
    {
      itkGenericExceptionMacro(<< "groupwise registration: patch half-widths must be finite and positive; got " << w);
    }
  }
  if (!(options.InitialSigmaMM > 0.0) || !(options.InitialSigmaDegrees > 0.0) || !(options.SearchRangeMM > 0.0) ||
      !(options.SearchRangeDegrees > 0.0))
  {
    itkGenericExceptionMacro(<< "groupwise registration: step sizes and search ranges must be positive");
  }
  CheckLabelMapMatches(ct, labels);
  const auto infos = ComputeLabelInfo(labels);
  if (infos.empty())
  {
    itkGenericExceptionMacro(<< "groupwise registration: the label map has no labelled voxel");
  }
  // The springs' centres and rest shape (checked before any work).
  std::vector<BiomechanicalConstraintTerm::PointType> centers;
  for (const auto & i : infos)
  {
    centers.push_back(i.Centroid);
  }
  const auto                    restShape = RestShapeInBlockOrder(infos, options.RestShape);
  const UltrasoundProbeGeometry probe =
    options.UseProbeGeometry ? options.Probe : UltrasoundProbeGeometry::MakeLinear(beamDirection);
  probe.Validate();
  // The depth check's direction: the linear probe's beam, the curvilinear probe's central beam.
  const auto beam = probe.GetCentralBeamDirection();
  for (const double d : options.DepthCheckShiftsMM)
  {
    if (!(d > 0.0) || !std::isfinite(d))
    {
      itkGenericExceptionMacro(<< "groupwise registration: depth-check shifts must be finite and positive; got " << d);
    }
  }

  UltrasoundMaskImageType::ConstPointer mask = options.Mask;
  if (!mask && options.FieldOfViewFromNonZero)
  {
    CheckImageIsUsable(us, "ultrasound volume");
    mask = MakeUltrasoundFieldOfViewMask(us);
  }

  // The CT through coupling gel (see the option), for both steps.
  CTImageType::ConstPointer ctPointer = ct;
  if (options.CouplingGel)
  {
    ctPointer = ReplaceOutsideAirWithCouplingGel(ct, options.AirThresholdHU, options.CouplingGelHU);
  }
  ct = ctPointer.GetPointer();

  UltrasoundGroupwiseRegistrationResult result;
  // 1. Rigid initialisation.
  RigidTransformType::Pointer rigid;
  if (options.RigidInitialization)
  {
    UltrasoundRigidRegistrationOptions ro = options.Rigid;
    ro.Mask = mask;
    ro.UseProbeGeometry = options.UseProbeGeometry;
    ro.Probe = options.Probe;
    ro.Simulation = options.Simulation;
    if (!options.RigidLevelSpacingMM.empty())
    {
      ro.ShrinkFactors = ShrinkFactorsForSpacing(options.RigidLevelSpacingMM, us);
    }
    // The gel is this function's option: applied above to the whole CT (or off).
    ro.CouplingGel = false;
    if (ro.MaximumNumberOfThreads == 0)
    {
      ro.MaximumNumberOfThreads = options.MaximumNumberOfThreads;
    }
    const auto r = RegisterUltrasoundRigid(ct, us, beamDirection, labels, init, ro);
    rigid = r.Transform;
    result.RigidSeconds = r.Seconds;
    result.Evaluations += r.Evaluations;
  }
  else
  {
    rigid = init ? ToRigidTransform(init, init->GetCenter()) : RigidTransformType::New();
  }
  result.Rigid = rigid;

  // 2. One block per vertebra, all starting at the rigid pose.
  auto param = VertebraRigidParameterization::New();
  param->InitializeFromPose(infos, rigid);
  const auto                                      tg = std::chrono::steady_clock::now();
  const auto                                      np = param->GetNumberOfParameters();
  const double                                    rr = options.InitialSigmaDegrees * M_PI / 180.0;
  const double                                    tr = options.InitialSigmaMM;
  const auto                                      start = param->GetParameters();
  CMAEvolutionStrategyOptimizerv4::ParametersType lower(np), upper(np);
  CMAEvolutionStrategyOptimizerv4::ScalesType     scales(np);
  for (unsigned i = 0; i < np; ++i)
  {
    const bool   rotation = (i % 6) < 3;
    const double range = rotation ? options.SearchRangeDegrees * M_PI / 180.0 : options.SearchRangeMM;
    lower[i] = start[i] - range;
    upper[i] = start[i] + range;
    // Scaled coordinates y = s x: rotations in rad, translations in units of tr/rr mm.
    scales[i] = rotation ? 1.0 : rr / tr;
  }
  const unsigned threads = options.MaximumNumberOfThreads > 0 ? options.MaximumNumberOfThreads
                                                              : MultiThreaderBase::GetGlobalDefaultNumberOfThreads();
  bool           allConverged = true;
  std::string    stops;
  const double   usSpacing = std::min({ us->GetSpacing()[0], us->GetSpacing()[1], us->GetSpacing()[2] });
  // Progress: the fraction of the groupwise levels' budgets (every level's runs), after the rigid step's.
  double budget = 0.0;
  for (size_t level = 0; level < shrinkFactors.size(); ++level)
  {
    budget += static_cast<double>(ValueForLevel(options.EvaluationsPerLevel, level, 2000u)) *
              std::max(1u, ValueForLevel(options.RunsPerLevel, level, 1u)) *
              (ValueForLevel(options.VertebraWisePerLevel, level, false) ? param->GetNumberOfBlocks() : 1u);
  }
  const SizeValueType groupwiseStartEvaluations = result.Evaluations;
  for (size_t level = 0; level < shrinkFactors.size(); ++level)
  {
    const bool finest = level + 1 == shrinkFactors.size();
    auto       lc2 = GroupwiseLC2Metric::New();
    lc2->SetFixedImage(us);
    lc2->SetMovingImage(ct);
    lc2->SetLabelImage(labels);
    if (mask)
    {
      lc2->SetFixedImageMask(mask);
    }
    lc2->SetParameterization(param);
    lc2->SetProbeGeometry(probe);
    lc2->SetSimulationParameters(options.Simulation);
    lc2->SetEvaluationShrinkFactor(shrinkFactors[level]);
    lc2->SetMinimumOverlapFraction(options.MinimumOverlapFraction);
    lc2->SetBoxMarginMM(options.BoxMarginMM);
    if (options.SoftTissueBackground)
    {
      lc2->SetBackgroundTransform(rigid);
      lc2->SetTissueShellMM(options.TissueShellMM);
    }
    lc2->SetFitBoneInterfaceValue(options.FitBoneInterfaceValue);
    using Measure = UltrasoundRigidRegistrationOptions::MeasureType;
    SetUltrasoundMeasure(lc2.GetPointer(),
                         ValueForLevel(options.MeasurePerLevel, level, Measure::IntensityGradientBeamPatches),
                         ValueForLevel(options.PatchHalfWidthMM, level, 5.0),
                         shrinkFactors[level] * usSpacing,
                         options.EchoDepthMM);
    lc2->SetMaximumNumberOfThreads(threads);
    auto term = BiomechanicalConstraintTerm::New();
    term->SetParameterization(param);
    term->SetCenters(centers);
    term->SetStiffnessMatrices(options.Stiffness);
    term->SetRestPose(options.RestPose);
    term->SetRestShapeTransforms(restShape);
    auto metric = BCLC2Metric::New();
    metric->SetSimilarityMetric(lc2);
    metric->SetConstraintTerm(term);
    metric->SetSigma(options.Sigma * ValueForLevel(options.SigmaScalePerLevel, level, 1.0));
    metric->Initialize();
    if (finest)
    {
      const auto current = param->GetParameters();
      param->SetParameters(start);
      result.MetricInitial = metric->GetValue();
      result.LC2Initial = metric->GetLastLC2();
      result.EnergyInitial = metric->GetLastEnergy();
      param->SetParameters(current);
    }
    auto   levelStart = param->GetParameters();
    double levelStartValue = metric->GetValue();
    if (level > 0 && !options.DepthCheckShiftsMM.empty())
    {
      // Depth check: the whole spine moved along the beam, from the unmoved pose, on this level's grid.
      const auto unmoved = levelStart;
      double     shift = 0.0;
      for (const double d : options.DepthCheckShiftsMM)
      {
        for (const double s : { d, -d })
        {
          param->SetParameters(unmoved);
          auto moved = param->GetParametersMovedInFixedSpace(s * beam);
          bool inside = true;
          for (unsigned i = 0; i < np; ++i)
          {
            inside = inside && moved[i] >= lower[i] && moved[i] <= upper[i];
          }
          if (!inside)
          {
            continue;
          }
          metric->SetParameters(moved);
          ++result.Evaluations;
          const double value = metric->GetValue();
          if (value < levelStartValue)
          {
            levelStart = moved;
            levelStartValue = value;
            shift = s;
          }
        }
      }
      metric->SetParameters(levelStart);
      result.DepthShiftMM += shift;
    }
    // History: the level's start value on its own grid, then one entry per generation.
    result.HistoryLevelStarts.push_back(result.History.size());
    result.History.emplace_back(result.Evaluations, levelStartValue);

    // RunsPerLevel independent CMA-ES runs from the level's start (own seeds,
    // the level's budget each); the best result wins. On a vertebra-wise
    // level the same runs search each vertebra in turn by itself (its 6
    // parameters, the others held where they are).
    const unsigned runs = std::max(1u, ValueForLevel(options.RunsPerLevel, level, 1u));
    const bool     vertebraWise = ValueForLevel(options.VertebraWisePerLevel, level, false);
    double         currentValue = levelStartValue;
    // One search of the entries `active` of the blocks' parameters through `searched` (the level's metric or a
    // subset of it); `block` only varies the seeds.
    auto search = [&](ObjectToObjectMetricBase * searched, const std::vector<unsigned> & active, unsigned block) {
      const auto                                      na = static_cast<unsigned>(active.size());
      const auto                                      full = param->GetParameters();
      CMAEvolutionStrategyOptimizerv4::ParametersType from(na), lo(na), hi(na);
      CMAEvolutionStrategyOptimizerv4::ScalesType     sc(na);
      for (unsigned k = 0; k < na; ++k)
      {
        from[k] = full[active[k]];
        lo[k] = lower[active[k]];
        hi[k] = upper[active[k]];
        sc[k] = scales[active[k]];
      }
      // One pool of single-threaded metric clones for the search's runs.
      ThreadPoolPopulationEvaluator::Pointer pool;
      if (threads > 1)
      {
        pool = ThreadPoolPopulationEvaluator::New();
        pool->SetNumberOfWorkUnits(threads);
        pool->SetMetricFactory([searched]() {
          LightObject::Pointer       c = searched->Clone();
          ObjectToObjectMetricBase * m = dynamic_cast<ObjectToObjectMetricBase *>(c.GetPointer());
          auto *                     subset = dynamic_cast<ParameterSubsetMetric *>(m);
          auto *                     bclc2 = dynamic_cast<BCLC2Metric *>(subset ? subset->GetMetric() : m);
          bclc2->GetSimilarityMetric()->SetMaximumNumberOfThreads(1);
          return ObjectToObjectMetricBase::Pointer(m);
        });
      }
      auto configure = [&](CMAEvolutionStrategyOptimizerv4 * optimizer, unsigned run) {
        optimizer->SetScales(sc);
        optimizer->SetInitialSigma(rr * std::pow(0.5, static_cast<double>(level)));
        optimizer->SetSeed(options.Seed + 7919u * static_cast<unsigned>(level) + 104729u * run + 15485863u * block);
        optimizer->SetPopulationSize(options.PopulationSize);
        optimizer->SetNumberOfRestarts(options.NumberOfRestarts);
        optimizer->SetMaximumNumberOfEvaluations(ValueForLevel(options.EvaluationsPerLevel, level, 2000u));
        optimizer->SetParametersTolerance(options.Epsilon * rr / tr);
        optimizer->SetFunctionTolerance(1e-7);
        optimizer->SetLowerBounds(lo);
        optimizer->SetUpperBounds(hi);
      };
      // History: the best value so far over the level's runs, one entry per generation, and each run's end
      // (the last generation may not have reported the run's final evaluations).
      const SizeValueType searchStartEvaluations = result.Evaluations;
      auto                record = [&](SizeValueType evaluations, double best, bool runEnd) {
        if (!runEnd || result.History.back().first != searchStartEvaluations + evaluations)
        {
          result.History.emplace_back(searchStartEvaluations + evaluations, best);
        }
        ReportProgress(options.Progress,
                       t0,
                       "groupwise level " + std::to_string(level + 1) + "/" + std::to_string(shrinkFactors.size()),
                       searchStartEvaluations + evaluations,
                       best,
                       static_cast<double>(searchStartEvaluations + evaluations - groupwiseStartEvaluations) /
                         std::max(1.0, budget));
      };
      const auto searches = RunIndependentCMAES(searched, from, currentValue, runs, pool, configure, record);
      allConverged = allConverged && searches.Converged;
      result.Evaluations += searches.Evaluations;
      currentValue = searches.BestValue;
      for (unsigned run = 0; run < runs; ++run)
      {
        std::ostringstream os;
        os << "groupwise level " << level << " (shrink " << shrinkFactors[level] << ")";
        if (vertebraWise)
        {
          os << " " << VertebraName(param->GetLabel(block));
        }
        if (runs > 1)
        {
          os << " run " << run;
        }
        os << ": " << searches.StopConditions[run];
        stops += (stops.empty() ? "" : "; ") + os.str();
      }
    };
    if (!vertebraWise)
    {
      std::vector<unsigned> all(np);
      for (unsigned i = 0; i < np; ++i)
      {
        all[i] = i;
      }
      search(metric, all, 0);
    }
    else
    {
      // From the middle vertebra outward (the rigid pose fits the middle
      // one best), each further one first tried attached to its inner
      // neighbour's pose (ChainedStarts).
      const unsigned        nb = param->GetNumberOfBlocks(), mid = nb / 2;
      std::vector<unsigned> order{ mid };
      for (unsigned k = 1; order.size() < nb; ++k)
      {
        if (k <= mid)
        {
          order.push_back(mid - k);
        }
        if (mid + k < nb)
        {
          order.push_back(mid + k);
        }
      }
      for (const unsigned b : order)
      {
        // Only b moves from here to its search's end: each evaluation composes b onto the others.
        lc2->SetVaryingBlock(static_cast<int>(b));
        if (options.ChainedStarts && b != mid)
        {
          const unsigned inner = b < mid ? b + 1 : b - 1;
          const auto     attached = ToRigidTransform(param->GetTransform(inner), param->GetTransform(b)->GetCenter());
          auto           here = param->GetParameters();
          auto           candidate = here;
          bool           inside = true;
          for (unsigned k = 0; k < VertebraRigidParameterization::BlockSize; ++k)
          {
            const unsigned i = b * VertebraRigidParameterization::BlockSize + k;
            candidate[i] = attached->GetParameters()[k];
            inside = inside && candidate[i] >= lower[i] && candidate[i] <= upper[i];
          }
          if (inside)
          {
            metric->SetParameters(candidate);
            ++result.Evaluations;
            const double value = metric->GetValue();
            if (value < currentValue)
            {
              currentValue = value;
              result.VertebraeChained.push_back(param->GetLabel(b));
              result.History.emplace_back(result.Evaluations, value);
            }
            else
            {
              metric->SetParameters(here);
            }
          }
        }
        std::vector<unsigned> active;
        for (unsigned k = 0; k < VertebraRigidParameterization::BlockSize; ++k)
        {
          active.push_back(b * VertebraRigidParameterization::BlockSize + k);
        }
        auto subset = ParameterSubsetMetric::New();
        subset->SetMetric(metric);
        subset->SetFullParameters(param->GetParameters());
        subset->SetActiveParameters(active);
        subset->Initialize();
        search(subset, active, b);
      }
      lc2->SetVaryingBlock(-1);
    }
    if (finest && options.KeepUnsupportedVertebraeAtRigid)
    {
      // Each vertebra keeps its groupwise pose only where that scores better
      // than the rigid pose: with the others left where they are, block b
      // back at the rigid pose changes only the patches about b (and b's
      // springs), so the comparison is local to b.
      auto current = param->GetParameters();
      metric->SetParameters(current);
      double valueNow = metric->GetValue();
      ++result.Evaluations;
      for (unsigned b = 0; b < param->GetNumberOfBlocks(); ++b)
      {
        auto moved = param->GetParameters();
        auto reset = moved;
        bool differs = false;
        for (unsigned k = 0; k < VertebraRigidParameterization::BlockSize; ++k)
        {
          const unsigned i = b * VertebraRigidParameterization::BlockSize + k;
          differs = differs || reset[i] != start[i];
          reset[i] = start[i];
        }
        if (!differs)
        {
          continue;
        }
        metric->SetParameters(reset);
        const double value = metric->GetValue();
        ++result.Evaluations;
        if (value <= valueNow)
        {
          valueNow = value;
          result.VertebraeKeptAtRigid.push_back(param->GetLabel(b));
        }
        else
        {
          metric->SetParameters(moved);
        }
      }
      result.History.emplace_back(result.Evaluations, valueNow);
    }
    if (finest)
    {
      result.MetricFinal = metric->GetValue();
      result.LC2Final = metric->GetLastLC2();
      result.EnergyFinal = metric->GetLastEnergy();
    }
  }
  result.Vertebrae = param;
  result.Converged = allConverged;
  result.StopReason = stops;
  const auto t1 = std::chrono::steady_clock::now();
  result.GroupwiseSeconds = std::chrono::duration<double>(t1 - tg).count();
  result.Seconds = std::chrono::duration<double>(t1 - t0).count();
  return result;
}

} // namespace spinereg
} // namespace itk
