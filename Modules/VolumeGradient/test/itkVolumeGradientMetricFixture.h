/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkVolumeGradientMetricFixture_h
#define itkVolumeGradientMetricFixture_h

// The gradient volumes, the Gaussian blob CT and the VGC metric fixture
// shared by the VolumeGradient module's unit tests.
#include "itkBestNeighborOptimizerv4.h"
#include "itkGradientImageSimilarity.h"
#include "itkGradientVolumeFilter.h"
#include "itkSerialPopulationEvaluator.h"
#include "itkThreadPoolPopulationEvaluator.h"
#include "itkSpineRegRigidPose.h"
#include "itkVolumeGradientImageToImageMetric.h"
#include "itkVolumeGradientPopulationEvaluator.h"
#include "itkVolumeGradientRenderingFilter.h"
#include "itkVolumeGradientTestHelpers.h"

#include "gtest/gtest.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <numeric>

namespace vgtest
{
using itk::GradientVolume;
using itk::GradientVolumeFilter;
using itk::VolumeGradientImageToImageMetric;

inline GradientVolume::Pointer
MakeGradientVolume(const CT * ct, GradientVolumeFilter::ThresholdModeEnum mode, double value, bool bricks = true)
{
  auto f = GradientVolumeFilter::New();
  f->SetInput(ct);
  f->SetThresholdMode(mode);
  f->SetThresholdValue(value);
  f->SetBuildBricks(bricks);
  f->Update();
  return f->GetGradientVolume();
}

inline double
Blob(const itk::Point<double, 3> & p)
{
  // smooth bright Gaussian blob (HU) off-centre in air, so mu is ~0 at the
  // volume's faces and the DRR has no silhouette of the box
  const double r2 = (p[0] - 3) * (p[0] - 3) + (p[1] + 2) * (p[1] + 2) + (p[2] - 1) * (p[2] - 1);
  return -1000.0 + 2000.0 * std::exp(-r2 / (2.0 * 6.0 * 6.0));
}

struct MetricFixture
{
  CT::Pointer                                ct;
  GradientVolume::Pointer                    gv;
  std::vector<itk::XRayViewGeometry>         views;
  std::vector<Proj::Pointer>                 xrays;
  itk::spinereg::RigidTransformType::Pointer truth;

  MetricFixture()
  {
    ct = MakeCT(48, 1.5, VertebraHU);
    gv = MakeGradientVolume(ct, GradientVolumeFilter::ThresholdModeEnum::FractionOfVoxels, 0.05);
    truth = itk::spinereg::MakeRigidTransform(itk::Point<double, 3>(0.0), 0.03, -0.02, 0.05, 1.0, -2.0, 1.5);
    views = { MakeView(0.0, 5.0, 112, 1.2), MakeView(90.0, -5.0, 112, 1.2) };
    for (unsigned v = 0; v < 2; ++v)
    {
      xrays.push_back(SimulateXRay(ct, views[v], truth, 10 + v));
    }
  }
  VolumeGradientImageToImageMetric::Pointer
  Metric(VolumeGradientImageToImageMetric::ModeEnum mode, unsigned nViews = 2) const
  {
    auto m = VolumeGradientImageToImageMetric::New();
    m->SetGradientVolume(gv);
    auto T = itk::spinereg::RigidTransformType::New();
    T->SetFixedParameters(truth->GetFixedParameters());
    T->SetParameters(truth->GetParameters());
    m->SetTransform(T);
    m->SetMode(mode);
    m->SetXRaySmoothingSigma(1.0);
    for (unsigned v = 0; v < nViews; ++v)
    {
      m->AddView(views[v], xrays[v]);
    }
    m->Initialize();
    return m;
  }
};

inline const MetricFixture &
Fixture()
{
  static MetricFixture f;
  return f;
}

} // namespace vgtest

#endif
