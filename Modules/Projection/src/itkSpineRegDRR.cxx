/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkSpineRegDRR.h"
#include "itkDRRImageFilter.h"

#include <algorithm>
#include <cctype>
#include <cmath>

namespace itk
{
namespace spinereg
{
DRRImageFilterEnums::Method
DRRMethodFromString(const std::string & name)
{
  std::string lower = name;
  std::transform(lower.begin(), lower.end(), lower.begin(), [](unsigned char c) { return std::tolower(c); });
  if (lower == "siddon")
  {
    return DRRImageFilterEnums::Method::Siddon;
  }
  if (lower == "trilinear")
  {
    return DRRImageFilterEnums::Method::Trilinear;
  }
  itkGenericExceptionMacro(<< "unknown DRR method \"" << name << "\"; use siddon or trilinear");
}

ProjectionImageType::Pointer
RenderDRR(const CTImageType *             ct,
          const XRayViewGeometry &        view,
          const Transform<double, 3, 3> * transform,
          const DRROptions &              options)
{
  if (ct == nullptr)
  {
    itkGenericExceptionMacro(<< "RenderDRR: no CT image");
  }
  if (options.Step < 0.0 || !std::isfinite(options.Step))
  {
    itkGenericExceptionMacro(<< "RenderDRR: the step must be positive (mm), or 0 for automatic; got " << options.Step);
  }
  using FilterType = DRRImageFilter<CTImageType, ProjectionImageType>;
  auto filter = FilterType::New();
  filter->SetInput(ct);
  filter->SetView(view);
  filter->SetTransform(transform);
  filter->SetMethod(options.Method);
  if (options.Step > 0.0)
  {
    filter->SetStepLength(options.Step);
  }
  if (options.UseThreshold)
  {
    filter->SetThreshold(options.Threshold);
  }
  filter->SetMuWater(options.MuWater);
  if (options.NumberOfThreads > 0)
  {
    filter->GetMultiThreader()->SetMaximumNumberOfThreads(options.NumberOfThreads);
    filter->SetNumberOfWorkUnits(options.NumberOfThreads);
  }
  filter->Update();
  ProjectionImageType::Pointer out = filter->GetOutput();
  out->DisconnectPipeline();
  return out;
}
} // namespace spinereg
} // namespace itk
