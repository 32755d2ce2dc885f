/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
// RegisterXRay's set-up: the method and optimiser names, the CT's preparation
// (gradient volume, region centroid) and the coarse-to-fine stage schedule.
#include "itkSpineRegXRayRegistration.h"
#include "itkGradientVolumeFilter.h"
#include "itkSpineRegIO.h"
#include "itkSpineRegLabelUtilities.h"
#include "itkSpineRegRigidPose.h"
#include "itkSpineRegResampleCT.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>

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
  if (name == "cmaes" || name == "cma-es")
  {
    return XRayOptimizerEnum::CMAES;
  }
  itkGenericExceptionMacro(<< "unknown optimizer \"" << name << "\" for register-xray (best-neighbor, cmaes, powell)");
}

std::string
XRayOptimizerToString(XRayOptimizerEnum o)
{
  switch (o)
  {
    case XRayOptimizerEnum::BestNeighbor:
      return "best-neighbor";
    case XRayOptimizerEnum::Powell:
      return "powell";
    case XRayOptimizerEnum::CMAES:
      return "cmaes";
  }
  return "?";
}

namespace
{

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

PreparedXRayCT
PrepareXRayCT(const CTImageType *             ct,
              const LabelImageType *          labels,
              int                             level,
              const XRayRegistrationOptions & options,
              bool                            keepAttenuation,
              bool                            buildBricks)
{
  const auto t0 = std::chrono::steady_clock::now();
  CheckImageIsUsable(ct, "CT");
  if (labels)
  {
    CheckLabelMapMatches(ct, labels);
  }
  const unsigned threads =
    options.NumberOfThreads ? options.NumberOfThreads : MultiThreaderBase::GetGlobalDefaultNumberOfThreads();
  PreparedXRayCT p;
  p.CentroidCT = RegionCentroid(ct, labels, labels ? level : 0);
  if (labels && level != 0)
  {
    for (const auto & info : ComputeLabelInfo(labels))
    {
      if (info.Label == level - 1 || info.Label == level + 1)
      {
        p.NeighbourOffsetsCT.push_back(info.Centroid - p.CentroidCT);
        p.NeighbourLevelSteps.push_back(info.Label - level);
      }
    }
  }
  if (!(options.MaximumCTSpacingMM >= 0.0) || !std::isfinite(options.MaximumCTSpacingMM))
  {
    itkGenericExceptionMacro(<< "RegisterXRay: MaximumCTSpacingMM must be finite and >= 0 (0: the CT's own grid), got "
                             << options.MaximumCTSpacingMM);
  }
  // A thick-slice CT: its registered region on a finer grid (the centroid and
  // the neighbours' offsets above come from the CT's own label map).
  CTImageType::Pointer    fineCT;
  LabelImageType::Pointer fineLabels;
  ResampleCoarseCT(ct,
                   labels,
                   labels ? level : 0,
                   options.MaximumCTSpacingMM,
                   options.MaskDilationRadius + 3,
                   threads,
                   fineCT,
                   fineLabels);
  // The mask's dilation keeps its physical size on the finer grid.
  unsigned dilation = options.MaskDilationRadius;
  if (fineCT)
  {
    double ratio = 1.0;
    for (unsigned d = 0; d < 3; ++d)
    {
      ratio = std::max(ratio, ct->GetSpacing()[d] / fineCT->GetSpacing()[d]);
    }
    dilation = static_cast<unsigned>(std::ceil(options.MaskDilationRadius * ratio - 1e-9));
    ct = fineCT;
    labels = fineLabels ? fineLabels.GetPointer() : labels;
  }
  auto gvf = GradientVolumeFilter::New();
  gvf->SetInput(ct);
  gvf->SetWindowMinimum(options.WindowMinimumHU);
  gvf->SetWindowMaximum(options.WindowMaximumHU);
  gvf->SetMuWater(options.MuWater);
  gvf->SetThresholdMode(GradientVolumeFilter::ThresholdModeEnum::FractionOfVoxels);
  gvf->SetThresholdValue(options.SignificantVoxelFraction);
  gvf->SetKeepAttenuationImage(keepAttenuation);
  gvf->SetBuildBricks(buildBricks);
  // Empty-block cells of 8^3 voxels (the filter's default is 4^3): on the full
  // phantom a VGR evaluation costs about 16 % less CPU (fewer, longer
  // empty-space steps; the same images, the skipping being exact) and the
  // cells with their bricks take 17.7 MB instead of 18.2 (1956 bricks of 9^3
  // voxels against 9682 of 5^3; 12^3 cells: 20.4 MB, 3 % faster still).
  gvf->SetOctreeBaseBlockSize(8);
  gvf->SetNumberOfWorkUnits(threads);
  if (labels)
  {
    gvf->SetMaskImage(labels);
    gvf->SetMaskLabel(level);
    gvf->SetMaskDilationRadius(dilation);
  }
  gvf->Update();
  p.Volume = gvf->GetGradientVolume();
  {
    // The coarse stages' subset: the strongest voxels, in the same raster order.
    const auto & all = p.Volume->Voxels;
    const double wanted = std::min(options.CoarseSignificantVoxelFraction, options.SignificantVoxelFraction) *
                          static_cast<double>(p.Volume->NumberOfEligibleVoxels);
    const SizeValueType keep =
      std::max<SizeValueType>(1, std::min<SizeValueType>(all.size(), static_cast<SizeValueType>(wanted)));
    std::vector<float> mag(all.size());
    for (size_t k = 0; k < all.size(); ++k)
    {
      const auto & g = all[k].Gradient;
      mag[k] = g[0] * g[0] + g[1] * g[1] + g[2] * g[2];
    }
    std::vector<float> sorted = mag;
    std::nth_element(sorted.begin(), sorted.begin() + (all.size() - keep), sorted.end());
    const float cut = sorted[all.size() - keep];
    auto        coarse = GradientVolume::New();
    coarse->GradientImage = p.Volume->GradientImage;
    coarse->AttenuationImage = p.Volume->AttenuationImage;
    coarse->Threshold = std::sqrt(static_cast<double>(cut));
    coarse->MaximumMagnitude = p.Volume->MaximumMagnitude;
    coarse->NumberOfEligibleVoxels = p.Volume->NumberOfEligibleVoxels;
    coarse->DenseGradientMemorySize = p.Volume->DenseGradientMemorySize;
    coarse->Voxels.reserve(keep);
    for (size_t k = 0; k < all.size(); ++k)
    {
      if (mag[k] >= cut)
      {
        coarse->Voxels.push_back(all[k]);
      }
    }
    p.CoarseVolume = coarse;
  }
  {
    // The registered region's size: the significant voxels' bounding box.
    float lo[3] = { 0.0f, 0.0f, 0.0f }, hi[3] = { 0.0f, 0.0f, 0.0f };
    for (size_t k = 0; k < p.Volume->Voxels.size(); ++k)
    {
      const auto & x = p.Volume->Voxels[k].Position;
      for (unsigned d = 0; d < 3; ++d)
      {
        lo[d] = k == 0 ? x[d] : std::min(lo[d], x[d]);
        hi[d] = k == 0 ? x[d] : std::max(hi[d], x[d]);
      }
    }
    p.RegionExtentMM = std::max(hi[0] - lo[0], std::max(hi[1] - lo[1], hi[2] - lo[2]));
  }
  p.WindowMinimumHU = options.WindowMinimumHU;
  p.WindowMaximumHU = options.WindowMaximumHU;
  p.MuWater = options.MuWater;
  p.SignificantVoxelFraction = options.SignificantVoxelFraction;
  p.Seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return p;
}

XRayRegistrationOptions
ResolveXRayStageSchedule(const PreparedXRayCT & prepared, const XRayRegistrationOptions & options)
{
  XRayRegistrationOptions o = options;
  if (o.SmoothingSigmaMM.empty() && o.InitialStep.empty())
  {
    if (prepared.RegionExtentMM >= o.WideScheduleExtentMM)
    {
      o.SmoothingSigmaMM = { 4.0, 2.0, 0.75 };
      o.InitialStep = { 8.0, 4.0, 1.0 };
    }
    else
    {
      o.SmoothingSigmaMM = { 2.0, 0.75 };
      o.InitialStep = { 4.0, 1.0 };
    }
  }
  if (o.SmoothingSigmaMM.empty() || o.SmoothingSigmaMM.size() != o.InitialStep.size())
  {
    itkGenericExceptionMacro(<< "RegisterXRay: SmoothingSigmaMM and InitialStep need one entry per stage (got "
                             << o.SmoothingSigmaMM.size() << " and " << o.InitialStep.size()
                             << "; leave both empty for the schedule from the region's size)");
  }
  return o;
}
} // namespace spinereg
} // namespace itk
