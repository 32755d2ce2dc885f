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
  return RenderDRRs(ct, std::vector<XRayViewGeometry>{ view }, transform, options).front();
}

namespace
{
template <typename TCTImage>
std::vector<ProjectionImageType::Pointer>
RenderDRRsOf(const TCTImage *                      ct,
             const std::vector<XRayViewGeometry> & views,
             const Transform<double, 3, 3> *       transform,
             const DRROptions &                    options)
{
  if (ct == nullptr)
  {
    itkGenericExceptionMacro(<< "RenderDRR: no CT image");
  }
  if (options.Step < 0.0 || !std::isfinite(options.Step))
  {
    itkGenericExceptionMacro(<< "RenderDRR: the step must be positive (mm), or 0 for automatic; got " << options.Step);
  }
  using FilterType = DRRImageFilter<TCTImage, ProjectionImageType>;
  auto filter = FilterType::New();
  filter->SetInput(ct);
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
  filter->SetStreamInput(options.StreamInput);
  if (views.empty())
  {
    return {};
  }
  // Grouped by preferred layout (stable, so one layout keeps the given order);
  // the layouts need the CT's information, which a reader has yet to read.
  filter->SetView(views.front());
  filter->UpdateOutputInformation();
  std::vector<size_t>       order(views.size());
  std::vector<unsigned int> axis(views.size());
  for (size_t k = 0; k < views.size(); ++k)
  {
    order[k] = k;
    axis[k] = filter->GetPreferredMemoryAxis(views[k]);
  }
  std::stable_sort(order.begin(), order.end(), [&](size_t a, size_t b) { return axis[a] < axis[b]; });
  std::vector<ProjectionImageType::Pointer> out(views.size());
  for (const size_t k : order)
  {
    filter->SetView(views[k]);
    filter->Update();
    out[k] = filter->GetOutput();
    out[k]->DisconnectPipeline();
  }
  return out;
}
} // namespace

std::vector<ProjectionImageType::Pointer>
RenderDRRs(const CTImageType *                   ct,
           const std::vector<XRayViewGeometry> & views,
           const Transform<double, 3, 3> *       transform,
           const DRROptions &                    options)
{
  return RenderDRRsOf(ct, views, transform, options);
}

std::vector<ProjectionImageType::Pointer>
RenderDRRs(const Image<short, 3> *               ct,
           const std::vector<XRayViewGeometry> & views,
           const Transform<double, 3, 3> *       transform,
           const DRROptions &                    options)
{
  return RenderDRRsOf(ct, views, transform, options);
}
} // namespace spinereg
} // namespace itk
