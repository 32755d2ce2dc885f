/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkSpineRegUltrasoundRegistration.h"

#include "itkCMAEvolutionStrategyOptimizerv4.h"
#include "itkLC2Metric.h"
#include "itkThreadPoolPopulationEvaluator.h"
#include "itkNormalVariateGenerator.h"
#include "itkOnePlusOneEvolutionaryOptimizerv4.h"
#include "itkSpineRegLabelUtilities.h"
#include "itkSpineRegRigidPose.h"

#include <chrono>
#include <sstream>

namespace itk
{
namespace spinereg
{
UltrasoundRigidRegistrationResult
RegisterUltrasoundRigid(const CTImageType *                        ct,
                        const UltrasoundImageType *                us,
                        const Vector<double, 3> &                  beamDirection,
                        const LabelImageType *                     labels,
                        const RigidTransformType *                 init,
                        const UltrasoundRigidRegistrationOptions & options)
{
  const auto t0 = std::chrono::steady_clock::now();
  if (!ct || !us)
  {
    itkGenericExceptionMacro(<< "RegisterUltrasoundRigid: the CT and the ultrasound volume are required");
  }
  if (options.ShrinkFactors.empty())
  {
    itkGenericExceptionMacro(<< "RegisterUltrasoundRigid: no resolution level");
  }
  const UltrasoundProbeGeometry probe =
    options.UseProbeGeometry ? options.Probe : UltrasoundProbeGeometry::MakeLinear(beamDirection);
  probe.Validate();

  // Rotation centre (ultrasound world): the labelled spine's centroid seen through the initial pose.
  RigidTransformType::InputPointType center;
  RigidTransformType::Pointer        initInverse;
  if (labels)
  {
    CheckLabelMapMatches(ct, labels);
    const auto infos = ComputeLabelInfo(labels);
    if (infos.empty())
    {
      itkGenericExceptionMacro(<< "RegisterUltrasoundRigid: the label map has no labelled voxel");
    }
    double            w = 0.0;
    Vector<double, 3> acc;
    acc.Fill(0.0);
    for (const auto & i : infos)
    {
      acc += i.Centroid.GetVectorFromOrigin() * static_cast<double>(i.NumberOfVoxels);
      w += static_cast<double>(i.NumberOfVoxels);
    }
    Point<double, 3> c;
    for (unsigned d = 0; d < 3; ++d)
    {
      c[d] = acc[d] / w;
    }
    center = init ? InvertRigid(init)->TransformPoint(c) : c;
  }
  else
  {
    ContinuousIndex<double, 3> ci;
    const auto                 r = us->GetLargestPossibleRegion();
    for (unsigned d = 0; d < 3; ++d)
    {
      ci[d] = r.GetIndex()[d] + 0.5 * (r.GetSize()[d] - 1.0);
    }
    us->TransformContinuousIndexToPhysicalPoint(ci, center);
  }
  RigidTransformType::Pointer transform;
  if (init)
  {
    transform = ToRigidTransform(init, center);
  }
  else
  {
    transform = RigidTransformType::New();
    transform->SetCenter(center);
  }

  const RigidTransformType::ParametersType initialParameters = transform->GetParameters();

  UltrasoundRigidRegistrationResult result;
  auto                              generator = Statistics::NormalVariateGenerator::New();
  generator->Initialize(static_cast<int>(options.Seed));
  bool        allConverged = true;
  std::string lastStop;
  for (size_t level = 0; level < options.ShrinkFactors.size(); ++level)
  {
    const bool finest = level + 1 == options.ShrinkFactors.size();
    auto       metric = LC2Metric::New();
    metric->SetFixedImage(us);
    metric->SetMovingImage(ct);
    metric->SetMovingTransform(transform);
    metric->SetProbeGeometry(probe);
    metric->SetSimulationParameters(options.Simulation);
    metric->SetEvaluationShrinkFactor(options.ShrinkFactors[level]);
    if (options.Mask)
    {
      metric->SetFixedImageMask(options.Mask);
    }
    metric->SetUsePatchLC2(finest && options.UsePatchLC2);
    metric->SetPatchRadius(options.PatchRadius);
    metric->SetMaximumNumberOfThreads(options.MaximumNumberOfThreads);
    metric->SetMinimumOverlapFraction(options.MinimumOverlapFraction);
    metric->Initialize();
    if (level == 0)
    {
      result.MetricInitial = metric->GetValue();
    }

    const double radiusFactor = std::pow(options.LevelRadiusFactor, static_cast<double>(level));
    const double tr = options.InitialTranslationRadius * radiusFactor;
    const double rr = options.InitialRotationRadius * radiusFactor;
    auto         pick = [level](const std::vector<unsigned int> & v, unsigned int fallback) {
      return v.empty() ? fallback : v[std::min(level, v.size() - 1)];
    };
    std::string stop;
    bool        converged = false;
    if (options.Optimizer == UltrasoundRigidRegistrationOptions::OptimizerType::CMAES)
    {
      auto optimizer = CMAEvolutionStrategyOptimizerv4::New();
      // Scaled coordinates y = s x: rotations in rad, translations in units of tr/rr mm.
      CMAEvolutionStrategyOptimizerv4::ScalesType scales(6);
      for (unsigned i = 0; i < 3; ++i)
      {
        scales[i] = 1.0;
        scales[i + 3] = rr / tr;
      }
      optimizer->SetScales(scales);
      optimizer->SetInitialSigma(rr);
      optimizer->SetSeed(options.Seed + 1000u * static_cast<unsigned>(level));
      optimizer->SetPopulationSize(options.PopulationSize);
      optimizer->SetNumberOfRestarts(options.NumberOfRestarts);
      optimizer->SetMaximumNumberOfEvaluations(pick(options.EvaluationsPerLevel, 400));
      optimizer->SetParametersTolerance(options.Epsilon * radiusFactor * rr / tr);
      optimizer->SetFunctionTolerance(1e-6);
      optimizer->SetMetric(metric);
      const unsigned                         threads = options.MaximumNumberOfThreads > 0
                                                         ? options.MaximumNumberOfThreads
                                                         : MultiThreaderBase::GetGlobalDefaultNumberOfThreads();
      ThreadPoolPopulationEvaluator::Pointer pool;
      if (threads > 1)
      {
        // One single-threaded metric clone per thread evaluates the population members.
        pool = ThreadPoolPopulationEvaluator::New();
        pool->SetNumberOfWorkUnits(threads);
        LC2Metric * parent = metric;
        pool->SetMetricFactory([parent]() {
          LC2Metric::Pointer c = parent->Clone();
          c->SetMaximumNumberOfThreads(1);
          return ObjectToObjectMetricBase::Pointer(c.GetPointer());
        });
        optimizer->SetPopulationEvaluator(pool);
      }
      optimizer->StartOptimization();
      stop = optimizer->GetStopConditionDescription();
      converged = stop.find("MaxEvaluations") == std::string::npos && stop.find("MaxIterations") == std::string::npos;
      result.Evaluations += optimizer->GetNumberOfEvaluations();
      transform->SetParameters(optimizer->GetBestPosition());
    }
    else
    {
      auto optimizer = OnePlusOneEvolutionaryOptimizerv4<double>::New();
      optimizer->SetNormalVariateGenerator(generator);
      // (1+1)-ES radius in mm; rotations scaled so that one radius is rr radians.
      optimizer->Initialize(tr, 1.1, std::pow(1.1, -0.25));
      OnePlusOneEvolutionaryOptimizerv4<double>::ScalesType scales(6);
      for (unsigned i = 0; i < 3; ++i)
      {
        scales[i] = tr / rr;
        scales[i + 3] = 1.0;
      }
      optimizer->SetScales(scales);
      optimizer->SetEpsilon(options.Epsilon * radiusFactor);
      optimizer->SetMaximumIteration(pick(options.IterationsPerLevel, 200));
      optimizer->SetMetric(metric);
      optimizer->SetCatchGetValueException(false);
      optimizer->StartOptimization();
      stop = optimizer->GetStopConditionDescription();
      converged = stop.find("Epsilon") != std::string::npos;
      result.Evaluations += metric->GetNumberOfEvaluations();
      transform->SetParameters(optimizer->GetCurrentPosition());
    }
    allConverged = allConverged && converged;
    std::ostringstream os;
    os << "level " << level << " (shrink " << options.ShrinkFactors[level] << "): " << stop;
    lastStop += (lastStop.empty() ? "" : "; ") + os.str();
    if (finest)
    {
      result.MetricFinal = metric->GetValue();
      if (options.ShrinkFactors.size() > 1)
      {
        // Report the initial value on the same (finest) grid as the final one.
        const auto best = transform->GetParameters();
        transform->SetParameters(initialParameters);
        result.MetricInitial = metric->GetValue();
        transform->SetParameters(best);
      }
    }
  }
  result.Transform = transform;
  result.Converged = allConverged;
  result.StopReason = lastStop;
  result.Seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return result;
}

} // namespace spinereg
} // namespace itk
