/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkSpineRegUltrasoundRegistration.h"

#include "itkLC2Metric.h"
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
    metric->Initialize();
    if (level == 0)
    {
      result.MetricInitial = metric->GetValue();
    }

    const double radiusFactor = std::pow(options.LevelRadiusFactor, static_cast<double>(level));
    const double tr = options.InitialTranslationRadius * radiusFactor;
    const double rr = options.InitialRotationRadius * radiusFactor;
    auto         optimizer = OnePlusOneEvolutionaryOptimizerv4<double>::New();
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
    const auto & its = options.IterationsPerLevel;
    optimizer->SetMaximumIteration(its.empty() ? 200 : its[std::min(level, its.size() - 1)]);
    optimizer->SetMetric(metric);
    optimizer->SetCatchGetValueException(false);
    optimizer->StartOptimization();
    const std::string stop = optimizer->GetStopConditionDescription();
    const bool        converged = stop.find("Epsilon") != std::string::npos;
    allConverged = allConverged && converged;
    std::ostringstream os;
    os << "level " << level << " (shrink " << options.ShrinkFactors[level]
       << "): " << (converged ? "converged" : "iteration limit") << " after " << optimizer->GetCurrentIteration()
       << " iterations";
    lastStop += (lastStop.empty() ? "" : "; ") + os.str();
    // The optimiser leaves the metric (and so the transform) at the best position.
    transform->SetParameters(optimizer->GetCurrentPosition());
    result.Evaluations += metric->GetNumberOfEvaluations();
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
