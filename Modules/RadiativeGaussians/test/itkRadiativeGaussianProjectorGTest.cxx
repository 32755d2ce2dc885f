/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkRadiativeGaussianProjector.h"
#include "itkRadiativeGaussianKernels.h"
#include "itkSpineRegRigidPose.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

namespace
{
using ProjectorType = itk::RadiativeGaussianProjector;
using itk::XRayViewGeometry;

XRayViewGeometry
ObliqueView(double gantry = 33.0, double cranio = -14.0)
{
  XRayViewGeometry::CArmParameters p;
  p.SourceToIsocenterDistance = 700;
  p.SourceToDetectorDistance = 1100;
  p.GantryAngleDegrees = gantry;
  p.CranioCaudalAngleDegrees = cranio;
  p.Isocenter[0] = 2;
  p.Isocenter[1] = -1;
  p.Isocenter[2] = 10;
  p.DetectorSize = { { 72, 60 } };
  p.DetectorSpacing[0] = 1.2;
  p.DetectorSpacing[1] = 1.0;
  p.PrincipalPointOffset = { { 3.0, -2.0 } };
  return XRayViewGeometry::FromCArm(p);
}

itk::RadiativeGaussianSet
SomeGaussians(int n, unsigned seed)
{
  itk::RadiativeGaussianSet        set;
  std::mt19937                     rng(seed);
  std::uniform_real_distribution<> u(-1, 1);
  for (int k = 0; k < n; ++k)
  {
    itk::RadiativeGaussianSet::Gaussian g;
    g.Density = 0.02 + 0.01 * u(rng);
    g.Center = { { 2 + 6 * u(rng), -1 + 6 * u(rng), 10 + 6 * u(rng) } };
    g.Quaternion = { { 1.0, 0.4 * u(rng), 0.4 * u(rng), 0.4 * u(rng) } };
    g.LogScale = { { std::log(2.5) + 0.3 * u(rng), std::log(1.5) + 0.3 * u(rng), std::log(3.0) + 0.3 * u(rng) } };
    set.AddGaussian(g);
  }
  return set;
}

// Brute force: Simpson quadrature of the set's density along the pixel's ray.
double
QuadratureAlongRay(const itk::RadiativeGaussianSet & set, const XRayViewGeometry & view, double i, double j)
{
  XRayViewGeometry::PointType  s;
  XRayViewGeometry::VectorType d;
  view.GetRay(i, j, s, d);
  const double L = d.GetNorm();
  const int    n = 4000;
  double       sum = 0;
  // lambda in [0.55, 0.72]: the Gaussians are near the isocentre (700 / 1100 = 0.636).
  const double l0 = 0.55, l1 = 0.72, h = (l1 - l0) / n;
  for (int k = 0; k <= n; ++k)
  {
    const double lam = l0 + k * h;
    const double f = set.Evaluate({ { s[0] + lam * d[0], s[1] + lam * d[1], s[2] + lam * d[2] } });
    sum += f * ((k == 0 || k == n) ? 1 : (k % 2 ? 4 : 2));
  }
  return sum * h / 3.0 * L;
}

itk::spinereg::RigidTransformType::Pointer
SomePose()
{
  itk::spinereg::RigidTransformType::InputPointType c;
  c[0] = 2;
  c[1] = 0;
  c[2] = 9;
  return itk::spinereg::MakeRigidTransform(c, 0.15, -0.1, 0.25, 1.5, -2.0, 0.8);
}
} // namespace

TEST(RadiativeGaussianProjector, SingleGaussianMatchesAnalyticIntegralOnObliqueRays)
{
  // An isotropic Gaussian: the integral along a ray at distance r from the centre
  // is rho sigma sqrt(2 pi) exp(-r^2 / (2 sigma^2)), whatever the ray's direction.
  itk::RadiativeGaussianSet           set;
  itk::RadiativeGaussianSet::Gaussian g;
  g.Density = 0.025;
  g.Center = { { 4, -3, 12 } };
  g.LogScale = { { std::log(3.0), std::log(3.0), std::log(3.0) } };
  set.AddGaussian(g);
  const auto view = ObliqueView();
  auto       projector = ProjectorType::New();
  projector->SetGaussians(set);
  projector->SetView(view);
  projector->SetCutoffSigma(20.0);
  auto image = projector->Render();
  ASSERT_EQ(image->GetLargestPossibleRegion().GetSize()[0], 72u);
  double maxVal = 0;
  for (unsigned j = 0; j < 60; j += 3)
  {
    for (unsigned i = 0; i < 72; i += 5)
    {
      XRayViewGeometry::PointType  s;
      XRayViewGeometry::VectorType d;
      view.GetRay(i, j, s, d);
      d.Normalize();
      XRayViewGeometry::VectorType cs;
      for (int k = 0; k < 3; ++k)
      {
        cs[k] = g.Center[k] - s[k];
      }
      const double  r2 = cs.GetSquaredNorm() - std::pow(cs * d, 2);
      const double  expected = 0.025 * 3.0 * std::sqrt(2 * M_PI) * std::exp(-r2 / 18.0);
      itk::Index<2> idx = { { i, j } };
      EXPECT_NEAR(image->GetPixel(idx), expected, 1e-6 * (1 + expected)) << i << "," << j;
      maxVal = std::max(maxVal, expected);
    }
  }
  EXPECT_GT(maxVal, 0.1);
}

TEST(RadiativeGaussianProjector, AnisotropicPosedSetMatchesQuadrature)
{
  const auto set = SomeGaussians(3, 5);
  const auto view = ObliqueView(71.0, 9.0);
  auto       pose = SomePose();
  auto       projector = ProjectorType::New();
  projector->SetGaussians(set);
  projector->SetView(view);
  projector->SetPose(pose);
  projector->SetCutoffSigma(6.0);
  auto       image = projector->Render();
  const auto moved = set.Transformed(pose);
  double     maxVal = 0;
  for (unsigned j = 2; j < 60; j += 7)
  {
    for (unsigned i = 1; i < 72; i += 6)
    {
      const double  expected = QuadratureAlongRay(moved, view, i, j);
      itk::Index<2> idx = { { i, j } };
      EXPECT_NEAR(image->GetPixel(idx), expected, 1e-5 * (1 + expected)) << i << "," << j;
      maxVal = std::max(maxVal, expected);
    }
  }
  EXPECT_GT(maxVal, 0.05);
}

TEST(RadiativeGaussianProjector, TilingAndThreadsDoNotChangeTheImage)
{
  const auto set = SomeGaussians(60, 9);
  const auto view = ObliqueView();
  auto       a = ProjectorType::New();
  a->SetGaussians(set);
  a->SetView(view);
  a->SetTileSize(1);
  a->SetNumberOfWorkUnits(1);
  auto ia = a->Render();
  auto b = ProjectorType::New();
  b->SetGaussians(set);
  b->SetView(view);
  b->SetTileSize(13);
  b->SetNumberOfWorkUnits(5);
  auto ib = b->Render();
  EXPECT_LT(b->GetNumberOfPairs(), 60u * 72u * 60u); // culling did something
  EXPECT_GT(b->GetNumberOfPairs(), 0u);
  for (size_t k = 0; k < 72 * 60; ++k)
  {
    ASSERT_EQ(ia->GetBufferPointer()[k], ib->GetBufferPointer()[k]) << k;
  }
}

TEST(RadiativeGaussianProjector, ConicCullingKeepsEveryRayWithinTheCutoff)
{
  // Elongated, rotated Gaussians on an oblique view with a short cut-off: every
  // pixel must get exactly the Gaussians whose ray passes within the cut-off
  // (brute force over all Gaussians and pixels), no more, no fewer.
  itk::RadiativeGaussianSet        set;
  std::mt19937                     rng(5);
  std::uniform_real_distribution<> u(-1, 1);
  for (int k = 0; k < 40; ++k)
  {
    itk::RadiativeGaussianSet::Gaussian g;
    g.Density = 0.02;
    g.Center = { { 2 + 25 * u(rng), -1 + 25 * u(rng), 10 + 25 * u(rng) } };
    g.Quaternion = { { u(rng), u(rng), u(rng), u(rng) } };
    g.LogScale = { { std::log(6.0), std::log(0.7), std::log(1.5) + 0.5 * u(rng) } };
    set.AddGaussian(g);
  }
  const auto   view = ObliqueView(47.0, 21.0);
  const double k = 2.0;
  auto         projector = ProjectorType::New();
  projector->SetGaussians(set);
  projector->SetView(view);
  projector->SetCutoffSigma(k);
  projector->SetTileSize(8);
  const auto image = projector->Render();
  size_t     within = 0;
  for (unsigned j = 0; j < 60; ++j)
  {
    for (unsigned i = 0; i < 72; ++i)
    {
      XRayViewGeometry::PointType  s;
      XRayViewGeometry::VectorType d;
      view.GetRay(i, j, s, d);
      const itk::radgs::Vec3 S(s[0], s[1], s[2]);
      const itk::radgs::Vec3 w = itk::radgs::Vec3(d[0], d[1], d[2]).normalized();
      double                 expected = 0;
      for (unsigned g = 0; g < set.GetNumberOfGaussians(); ++g)
      {
        const double *         q = set.GetGaussianParameters(g);
        const itk::radgs::Mat3 M =
          itk::radgs::InverseCovariance(itk::radgs::QuaternionToRotation(itk::radgs::Vec4(q[4], q[5], q[6], q[7])),
                                        itk::radgs::Vec3(q[8], q[9], q[10]));
        itk::radgs::LineIntegralTerms terms;
        if (itk::radgs::GaussianLineIntegral(q[0], itk::radgs::Vec3(q[1], q[2], q[3]), M, S, w, k * k, terms))
        {
          expected += terms.Value;
          ++within;
        }
      }
      itk::Index<2> idx = { { i, j } };
      ASSERT_NEAR(image->GetPixel(idx), expected, 1e-6 * (1 + expected)) << i << "," << j;
    }
  }
  EXPECT_GT(within, 500u);
  // The boxes are tight: the pairs tested are within a few times those inside the cut-off.
  EXPECT_LT(projector->GetNumberOfPairs(), 3 * within);
}

TEST(RadiativeGaussianProjector, ChangingTheSetOrViewAfterARenderIsSeen)
{
  const auto setA = SomeGaussians(8, 3);
  const auto setB = SomeGaussians(8, 4);
  auto       p = ProjectorType::New();
  p->SetView(ObliqueView());
  p->SetGaussians(setA);
  p->Render();
  p->SetGaussians(setB);
  p->SetView(ObliqueView(40.0, -10.0));
  const auto again = p->Render();
  auto       fresh = ProjectorType::New();
  fresh->SetView(ObliqueView(40.0, -10.0));
  fresh->SetGaussians(setB);
  const auto expected = fresh->Render();
  for (size_t k = 0; k < 72 * 60; ++k)
  {
    ASSERT_EQ(again->GetBufferPointer()[k], expected->GetBufferPointer()[k]) << k;
  }
}

TEST(RadiativeGaussianProjector, GradientsMatchFiniteDifferencesForEveryParameterAndThePose)
{
  const auto set = SomeGaussians(3, 21);
  const auto view = ObliqueView();
  auto       pose = SomePose();
  auto       projector = ProjectorType::New();
  projector->SetGaussians(set);
  projector->SetView(view);
  projector->SetPose(pose);
  projector->SetCutoffSigma(8.0);
  auto                             weights = view.AllocateImage();
  std::mt19937                     rng(4);
  std::uniform_real_distribution<> u(-1, 1);
  for (size_t k = 0; k < 72 * 60; ++k)
  {
    weights->GetBufferPointer()[k] = static_cast<float>(u(rng));
  }
  std::vector<double>             grad;
  ProjectorType::PoseGradientType poseGrad;
  projector->ComputeGradient(weights, grad, &poseGrad);
  ASSERT_EQ(grad.size(), 33u);
  // Double-precision loss through the kernels would hide float rounding; the
  // rendered image is float, so use central differences with a moderate step.
  auto loss = [&](const itk::RadiativeGaussianSet & s, const itk::spinereg::RigidTransformType * p) {
    auto pr = ProjectorType::New();
    pr->SetGaussians(s);
    pr->SetView(view);
    pr->SetPose(p);
    pr->SetCutoffSigma(8.0);
    auto   img = pr->Render();
    double l = 0;
    for (size_t k = 0; k < 72 * 60; ++k)
    {
      l += static_cast<double>(weights->GetBufferPointer()[k]) * img->GetBufferPointer()[k];
    }
    return l;
  };
  double scale = 0;
  for (double g : grad)
  {
    scale = std::max(scale, std::abs(g));
  }
  const char * kinds[11] = { "density", "cx", "cy", "cz", "qw", "qx", "qy", "qz", "sx", "sy", "sz" };
  for (size_t k = 0; k < grad.size(); ++k)
  {
    auto         sp = set, sm = set;
    const double h = 1e-3;
    sp.GetParameters()[k] += h;
    sm.GetParameters()[k] -= h;
    const double fd = (loss(sp, pose) - loss(sm, pose)) / (2 * h);
    EXPECT_NEAR(grad[k], fd, 1e-3 * scale + 1e-4) << "Gaussian " << k / 11 << " " << kinds[k % 11];
  }
  double pscale = 0;
  for (double g : poseGrad)
  {
    pscale = std::max(pscale, std::abs(g));
  }
  EXPECT_GT(pscale, 0.0);
  for (unsigned k = 0; k < 6; ++k)
  {
    auto         pp = itk::spinereg::RigidTransformType::New();
    auto         pm = itk::spinereg::RigidTransformType::New();
    const double h = k < 3 ? 1e-4 : 1e-3;
    auto         par = pose->GetParameters();
    pp->SetFixedParameters(pose->GetFixedParameters());
    pm->SetFixedParameters(pose->GetFixedParameters());
    par[k] += h;
    pp->SetParameters(par);
    par[k] -= 2 * h;
    pm->SetParameters(par);
    const double fd = (loss(set, pp) - loss(set, pm)) / (2 * h);
    EXPECT_NEAR(poseGrad[k], fd, 2e-3 * pscale + 1e-4) << "pose parameter " << k;
  }
}

TEST(RadiativeGaussianProjector, BadInputThrows)
{
  auto projector = ProjectorType::New();
  projector->SetView(ObliqueView());
  EXPECT_THROW(projector->Render(), itk::ExceptionObject); // empty set
  // A set far from the view: the view misses the Gaussians.
  auto far = SomeGaussians(5, 2);
  for (unsigned i = 0; i < far.GetNumberOfGaussians(); ++i)
  {
    far.GetGaussianParameters(i)[3] += 400.0;
  }
  projector->SetGaussians(far);
  EXPECT_THROW(projector->Render(), itk::ExceptionObject);
  // Degenerate covariance.
  auto degenerate = SomeGaussians(2, 2);
  degenerate.GetParameters()[8] = -20.0;
  projector->SetGaussians(degenerate);
  EXPECT_THROW(projector->Render(), itk::ExceptionObject);
  // Wrong-size upstream image.
  projector->SetGaussians(SomeGaussians(2, 2));
  auto         small = itk::spinereg::ProjectionImageType::New();
  itk::Size<2> sz = { { 10, 10 } };
  small->SetRegions(sz);
  small->Allocate();
  std::vector<double> g;
  EXPECT_THROW(projector->ComputeGradient(small, g, nullptr), itk::ExceptionObject);
  // An unset view.
  auto p2 = ProjectorType::New();
  p2->SetGaussians(SomeGaussians(2, 2));
  EXPECT_THROW(p2->Render(), itk::ExceptionObject);
}
