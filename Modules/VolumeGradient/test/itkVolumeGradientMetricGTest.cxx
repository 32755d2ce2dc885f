/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkVolumeGradientMetricFixture.h"


using namespace vgtest;

TEST(VolumeGradientMetric, VGCEqualsTheSlowCorrelation)
{
  const auto & F = Fixture();
  auto         m = F.Metric(VolumeGradientImageToImageMetric::ModeEnum::VGC, 1);
  auto         T = m->GetModifiableTransform();
  auto         p = T->GetParameters();
  p[0] += 0.02;
  p[4] += 1.5;
  m->SetParameters(p);
  Proj::Pointer xu, xv;
  m->GetXRayGradients(0, xu, xv);
  const auto & view = F.views[0];
  auto         inv = itk::spinereg::InvertRigid(static_cast<itk::spinereg::RigidTransformType *>(T));
  const auto   A = T->GetMatrix();
  double       sum = 0, sumG = 0, ss = 0;
  const auto   nu = view.GetSize()[0], nv = view.GetSize()[1];
  auto         bilinear = [&](const Proj * img, double x, double y) {
    itk::ContinuousIndex<double, 2> ci;
    ci[0] = x;
    ci[1] = y;
    const long   i0 = std::min<long>(static_cast<long>(x), nu - 2), j0 = std::min<long>(static_cast<long>(y), nv - 2);
    const double fx = x - i0, fy = y - j0;
    auto         at = [&](long i, long j) { return static_cast<double>(img->GetBufferPointer()[j * nu + i]); };
    return (1 - fx) * (1 - fy) * at(i0, j0) + fx * (1 - fy) * at(i0 + 1, j0) + (1 - fx) * fy * at(i0, j0 + 1) +
           fx * fy * at(i0 + 1, j0 + 1);
  };
  for (const auto & v : F.gv->Voxels)
  {
    itk::Point<double, 3>  x;
    itk::Vector<double, 3> g;
    for (unsigned d = 0; d < 3; ++d)
    {
      x[d] = v.Position[d];
      g[d] = v.Gradient[d];
    }
    sumG += g.GetNorm();
    const auto w = inv->TransformPoint(x);
    // world gradient A^T g
    itk::Vector<double, 3> gw;
    for (unsigned r = 0; r < 3; ++r)
      gw[r] = A(0, r) * g[0] + A(1, r) * g[1] + A(2, r) * g[2];
    double i, j, lambda;
    if (!view.Project(w, i, j, &lambda) || i < 0 || j < 0 || i > nu - 1 || j > nv - 1)
      continue;
    const double gu = gw * view.GetDetectorU() * view.GetSpacing()[0];
    const double gv = gw * view.GetDetectorV() * view.GetSpacing()[1];
    sum += lambda * (gu * bilinear(xu, i, j) + gv * bilinear(xv, i, j));
  }
  for (size_t k = 0; k < nu * nv; ++k)
  {
    ss += std::pow(xu->GetBufferPointer()[k], 2) + std::pow(xv->GetBufferPointer()[k], 2);
  }
  const double norm = sumG * view.GetSpacing()[0] * std::sqrt(ss / (2.0 * nu * nv));
  EXPECT_NEAR(m->GetValue(), -sum / norm, 1e-6 * std::abs(sum / norm) + 1e-12);
  EXPECT_GT(m->CountProjectedVoxels(0), F.gv->Voxels.size() / 2);
}

TEST(VolumeGradientMetric, VGCAnalyticDerivativeMatchesFiniteDifferences)
{
  const auto & F = Fixture();
  auto         m = F.Metric(VolumeGradientImageToImageMetric::ModeEnum::VGC, 2);
  auto         p = m->GetParameters();
  p[0] += 0.03;
  p[1] -= 0.02;
  p[2] += 0.04;
  p[3] += 2.0;
  p[4] -= 1.0;
  p[5] += 1.5;
  m->SetParameters(p);
  VolumeGradientImageToImageMetric::DerivativeType d;
  double                                           value;
  m->GetValueAndDerivative(value, d);
  EXPECT_NEAR(value, m->GetValue(), 1e-12);
  for (unsigned k = 0; k < 6; ++k)
  {
    const double h = k < 3 ? 2e-5 : 2e-3;
    auto         a = p, b = p;
    a[k] += h;
    b[k] -= h;
    const double fd = (m->EvaluateAt(a) - m->EvaluateAt(b)) / (2 * h);
    // ITK v4: derivative = -gradient
    EXPECT_NEAR(-d[k], fd, 0.02 * std::abs(fd) + 1e-4 * (k < 3 ? 1.0 : 0.02)) << "parameter " << k;
  }
}

TEST(VolumeGradientMetric, EveryModeIsBestAtTheTruePose)
{
  const auto & F = Fixture();
  using M = VolumeGradientImageToImageMetric::ModeEnum;
  for (M mode : { M::VRT, M::VGR, M::VGC, M::NormalizedVGC })
  {
    auto         m = F.Metric(mode, 2);
    const auto   p0 = m->GetParameters();
    const double v0 = m->GetValue();
    EXPECT_LT(v0, 0.0) << VolumeGradientImageToImageMetric::ModeToString(mode);
    for (unsigned k = 0; k < 6; ++k)
    {
      for (double s : { -1.0, 1.0 })
      {
        auto p = p0;
        p[k] += s * (k < 3 ? 4.0 * M_PI / 180.0 : 4.0);
        EXPECT_GT(m->EvaluateAt(p), v0) << VolumeGradientImageToImageMetric::ModeToString(mode) << " parameter " << k;
      }
    }
  }
}

TEST(VolumeGradientMetric, BadInputThrows)
{
  const auto & F = Fixture();
  using M = VolumeGradientImageToImageMetric::ModeEnum;
  auto make = [&](const Proj * xray, const itk::XRayViewGeometry & view, double shiftMM) {
    auto m = VolumeGradientImageToImageMetric::New();
    m->SetGradientVolume(F.gv);
    auto T = itk::spinereg::MakeRigidTransform(itk::Point<double, 3>(0.0), 0, 0, 0, shiftMM, 0, 0);
    m->SetTransform(T.GetPointer());
    m->SetMode(M::VGC);
    m->AddView(view, xray);
    return m;
  };
  // blank X-ray
  auto blank = F.views[0].AllocateImage();
  blank->FillBuffer(1.5f);
  EXPECT_THROW(make(blank, F.views[0], 0.0)->Initialize(), itk::ExceptionObject);
  // no overlap: the CT is 800 mm away from every ray that reaches the detector
  EXPECT_THROW(make(F.xrays[0], F.views[0], 800.0)->Initialize(), itk::ExceptionObject);
  // X-ray of the wrong size for its view
  EXPECT_THROW(make(F.xrays[0], MakeView(0.0, 0.0, 64, 1.2), 0.0)->Initialize(), itk::ExceptionObject);
  // no view
  auto m = VolumeGradientImageToImageMetric::New();
  m->SetGradientVolume(F.gv);
  m->SetTransform(itk::spinereg::RigidTransformType::New().GetPointer());
  EXPECT_THROW(m->Initialize(), itk::ExceptionObject);
  // evaluating before Initialize
  EXPECT_THROW(make(F.xrays[0], F.views[0], 0.0)->GetValue(), itk::ExceptionObject);
  // VRT without the attenuation image
  auto gvNoMu = GradientVolume::New();
  gvNoMu->Voxels = F.gv->Voxels;
  auto m2 = make(F.xrays[0], F.views[0], 0.0);
  m2->SetGradientVolume(gvNoMu);
  m2->SetMode(M::VRT);
  EXPECT_THROW(m2->Initialize(), itk::ExceptionObject);
}
