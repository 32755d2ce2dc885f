/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkSpineRegXRayRegistration.h"
#include "itkBestNeighborOptimizerv4.h"
#include "itkGradientVolumeFilter.h"
#include "itkMultiThreaderBase.h"
#include "itkPowellOptimizerv4.h"
#include "itkSpineRegIO.h"
#include "itkSpineRegLabelUtilities.h"
#include "itkSpineRegRigidPose.h"
#include "itkVolumeGradientImageToImageMetric.h"

#include <nlohmann/json.hpp>

#include <chrono>
#include <cmath>

namespace itk
{
namespace spinereg
{
XRayRegistrationMethodEnum
XRayRegistrationMethodFromString(const std::string & name)
{
  if (name == "vrt")
  {
    return XRayRegistrationMethodEnum::VRT;
  }
  if (name == "vgr")
  {
    return XRayRegistrationMethodEnum::VGR;
  }
  if (name == "vgc")
  {
    return XRayRegistrationMethodEnum::VGC;
  }
  if (name == "nvgc" || name == "normalized-vgc")
  {
    return XRayRegistrationMethodEnum::NormalizedVGC;
  }
  itkGenericExceptionMacro(<< "unknown registration method \"" << name << "\" (vrt, vgr, vgc or nvgc)");
}

std::string
XRayRegistrationMethodToString(XRayRegistrationMethodEnum m)
{
  switch (m)
  {
    case XRayRegistrationMethodEnum::VRT:
      return "vrt";
    case XRayRegistrationMethodEnum::VGR:
      return "vgr";
    case XRayRegistrationMethodEnum::VGC:
      return "vgc";
    case XRayRegistrationMethodEnum::NormalizedVGC:
      return "nvgc";
  }
  return "?";
}

XRayOptimizerEnum
XRayOptimizerFromString(const std::string & name)
{
  if (name == "best-neighbor" || name == "best-neighbour" || name == "bn")
  {
    return XRayOptimizerEnum::BestNeighbor;
  }
  if (name == "powell")
  {
    return XRayOptimizerEnum::Powell;
  }
  itkGenericExceptionMacro(<< "unknown optimizer \"" << name << "\" for register-xray here (best-neighbor, powell)");
}

namespace
{
VolumeGradientImageToImageMetric::ModeEnum
ToMode(XRayRegistrationMethodEnum m)
{
  switch (m)
  {
    case XRayRegistrationMethodEnum::VRT:
      return VolumeGradientImageToImageMetric::ModeEnum::VRT;
    case XRayRegistrationMethodEnum::VGR:
      return VolumeGradientImageToImageMetric::ModeEnum::VGR;
    case XRayRegistrationMethodEnum::VGC:
      return VolumeGradientImageToImageMetric::ModeEnum::VGC;
    case XRayRegistrationMethodEnum::NormalizedVGC:
      return VolumeGradientImageToImageMetric::ModeEnum::NormalizedVGC;
  }
  return VolumeGradientImageToImageMetric::ModeEnum::VGC;
}

Point<double, 3>
RegionCentroid(const CTImageType * ct, const LabelImageType * labels, int level)
{
  if (labels)
  {
    if (level != 0)
    {
      return GetLabelInfo(labels, level).Centroid;
    }
    const auto infos = ComputeLabelInfo(labels);
    if (infos.empty())
    {
      itkGenericExceptionMacro(<< "the label map has no non-zero label");
    }
    Point<double, 3> c;
    c.Fill(0.0);
    double n = 0.0;
    for (const auto & i : infos)
    {
      for (unsigned d = 0; d < 3; ++d)
      {
        c[d] += i.Centroid[d] * i.NumberOfVoxels;
      }
      n += i.NumberOfVoxels;
    }
    for (unsigned d = 0; d < 3; ++d)
    {
      c[d] /= n;
    }
    return c;
  }
  const auto                 sz = ct->GetLargestPossibleRegion().GetSize();
  ContinuousIndex<double, 3> ci;
  for (unsigned d = 0; d < 3; ++d)
  {
    ci[d] = 0.5 * (sz[d] - 1.0);
  }
  Point<double, 3> c;
  ct->TransformContinuousIndexToPhysicalPoint(ci, c);
  return c;
}
} // namespace

XRayRegistrationResult
RegisterXRay(const CTImageType *                                    ct,
             const LabelImageType *                                 labels,
             int                                                    level,
             const std::vector<ProjectionImageType::ConstPointer> & xrays,
             const std::vector<XRayViewGeometry> &                  views,
             XRayRegistrationMethodEnum                             method,
             XRayOptimizerEnum                                      optimizer,
             const RigidTransformType *                             init,
             const XRayRegistrationOptions &                        options)
{
  const auto t0 = std::chrono::steady_clock::now();
  CheckImageIsUsable(ct, "CT");
  if (xrays.empty() || xrays.size() != views.size())
  {
    itkGenericExceptionMacro(<< "RegisterXRay needs one view per X-ray (got " << xrays.size() << " X-rays and "
                             << views.size() << " views)");
  }
  if (labels)
  {
    CheckLabelMapMatches(ct, labels);
  }
  if (options.SmoothingSigmaMM.empty() || options.SmoothingSigmaMM.size() != options.InitialStep.size())
  {
    itkGenericExceptionMacro(<< "RegisterXRay: SmoothingSigmaMM and InitialStep need one entry per stage");
  }
  const unsigned threads =
    options.NumberOfThreads ? options.NumberOfThreads : MultiThreaderBase::GetGlobalDefaultNumberOfThreads();

  // Pose with its centre at the registered region's centroid (in world space).
  const Point<double, 3>      centroidCT = RegionCentroid(ct, labels, labels ? level : 0);
  RigidTransformType::Pointer T;
  if (init)
  {
    auto inv = InvertRigid(init);
    T = ToRigidTransform(init, inv->TransformPoint(centroidCT));
  }
  else
  {
    T = MakeRigidTransform(centroidCT, 0, 0, 0, 0, 0, 0);
  }
  const RigidTransformType::ParametersType initialParameters = T->GetParameters();

  auto gvf = GradientVolumeFilter::New();
  gvf->SetInput(ct);
  gvf->SetWindowMinimum(options.WindowMinimumHU);
  gvf->SetWindowMaximum(options.WindowMaximumHU);
  gvf->SetMuWater(options.MuWater);
  gvf->SetThresholdMode(GradientVolumeFilter::ThresholdModeEnum::FractionOfVoxels);
  gvf->SetThresholdValue(options.SignificantVoxelFraction);
  gvf->SetKeepAttenuationImage(method == XRayRegistrationMethodEnum::VRT);
  gvf->SetNumberOfWorkUnits(threads);
  if (labels)
  {
    gvf->SetMaskImage(labels);
    gvf->SetMaskLabel(level);
    gvf->SetMaskDilationRadius(options.MaskDilationRadius);
  }
  gvf->Update();
  GradientVolume::Pointer gv = gvf->GetGradientVolume();

  XRayRegistrationResult result;
  result.NumberOfSignificantVoxels = gv->Voxels.size();
  result.PreprocessingSeconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();

  OptimizerParameters<double> scales(6);
  for (unsigned k = 0; k < 3; ++k)
  {
    scales[k] = 180.0 / itk::Math::pi; // step 1 = one degree
    scales[k + 3] = 1.0;               // step 1 = one mm
  }
  const unsigned                            stages = static_cast<unsigned>(options.SmoothingSigmaMM.size());
  VolumeGradientImageToImageMetric::Pointer metric;
  SizeValueType                             evaluations = 0;
  for (unsigned s = 0; s < stages; ++s)
  {
    metric = VolumeGradientImageToImageMetric::New();
    metric->SetGradientVolume(gv);
    metric->SetTransform(T);
    metric->SetMode(ToMode(method));
    metric->SetSimilarity(options.Similarity);
    metric->SetStepLength(options.StepLengthMM);
    const bool   rendered = method != XRayRegistrationMethodEnum::VGC;
    const double targetPixel = s == 0 ? options.CoarsePixelMM : options.FinePixelMM;
    const double pixel = std::min(views[0].GetSpacing()[0], views[0].GetSpacing()[1]);
    unsigned     shrink = rendered ? std::max(1u, static_cast<unsigned>(std::floor(targetPixel / pixel + 1e-9))) : 1u;
    metric->SetDetectorShrinkFactor(shrink);
    metric->SetXRaySmoothingSigma(options.SmoothingSigmaMM[s] / (pixel * shrink));
    metric->SetNumberOfWorkUnits(optimizer == XRayOptimizerEnum::Powell ? threads : 1);
    for (size_t v = 0; v < views.size(); ++v)
    {
      metric->AddView(views[v], xrays[v]);
    }
    metric->Initialize();
    const SizeValueType budgetLeft =
      options.MaximumEvaluations > evaluations ? options.MaximumEvaluations - evaluations : 0;
    const double minStep = s + 1 < stages ? 0.5 * options.InitialStep[s + 1] : options.MinimumStep;
    if (optimizer == XRayOptimizerEnum::BestNeighbor)
    {
      auto opt = BestNeighborOptimizerv4::New();
      opt->SetMetric(metric);
      opt->SetScales(scales);
      opt->SetNumberOfWorkUnits(threads);
      opt->SetInitialStepLength(options.InitialStep[s]);
      opt->SetMinimumStepLength(minStep);
      opt->SetMaximumNumberOfEvaluations(budgetLeft);
      opt->StartOptimization();
      result.StopReason = opt->GetStopConditionDescription();
      result.Converged = opt->GetStopCondition() == BestNeighborOptimizerv4::StopConditionEnum::MinimumStepReached;
    }
    else
    {
      auto opt = PowellOptimizerv4<double>::New();
      opt->SetMetric(metric);
      opt->SetScales(scales);
      opt->SetStepLength(options.InitialStep[s]);
      opt->SetStepTolerance(minStep);
      opt->SetValueTolerance(1e-6);
      opt->SetMaximumIteration(50);
      opt->SetMaximumLineIteration(12);
      opt->StartOptimization();
      result.StopReason = opt->GetStopConditionDescription();
      result.Converged = opt->GetCurrentIteration() < 50;
      T->SetParameters(opt->GetCurrentPosition());
    }
    evaluations += metric->GetNumberOfEvaluations();
  }
  // Report both values with the finest stage's metric.
  result.MetricFinal = metric->GetValue();
  const RigidTransformType::ParametersType finalParameters = T->GetParameters();
  result.MetricInitial = metric->EvaluateAt(initialParameters);
  result.Evaluations = evaluations;
  result.Transform = T;
  result.Seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return result;
}

std::string
XRayRegistrationResultToJSON(const XRayRegistrationResult & r, XRayRegistrationMethodEnum method)
{
  nlohmann::json j;
  j["metric_initial"] = r.MetricInitial;
  j["metric_final"] = r.MetricFinal;
  j["evaluations"] = r.Evaluations;
  j["seconds"] = r.Seconds;
  j["converged"] = r.Converged;
  j["stop_reason"] = r.StopReason;
  j["method"] = XRayRegistrationMethodToString(method);
  j["significant_voxels"] = r.NumberOfSignificantVoxels;
  j["preprocessing_seconds"] = r.PreprocessingSeconds;
  if (r.Transform)
  {
    const auto p = r.Transform->GetParameters();
    const auto c = r.Transform->GetCenter();
    j["parameters"] = { p[0], p[1], p[2], p[3], p[4], p[5] };
    j["center"] = { c[0], c[1], c[2] };
  }
  return j.dump(2);
}

} // namespace spinereg
} // namespace itk
