/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkVolumeGradientMetricFixture.h"


using namespace vgtest;

TEST(VolumeGradientRendering, MatchesFiniteDifferencesOfTheDRR)
{
  auto ct = MakeCT(48, 1.0, Blob);
  auto gv = MakeGradientVolume(ct, GradientVolumeFilter::ThresholdModeEnum::Absolute, 0.0);
  auto view = MakeView(35.0, 15.0, 96, 1.0);
  auto T = itk::spinereg::MakeRigidTransform(itk::Point<double, 3>(0.0), 0.1, -0.05, 0.2, 2.0, -1.0, 3.0);
  auto vgr = itk::VolumeGradientRenderingFilter::New();
  vgr->SetGradientVolume(gv);
  vgr->SetView(view);
  vgr->SetTransform(T);
  vgr->SetStepLength(0.5);
  vgr->UseOctreeOff();
  vgr->Update();
  const unsigned     n = 96;
  std::vector<float> drr(n * n);
  itk::spinereg::detail::RenderAttenuationDRR(gv->AttenuationImage, view, T, 0.5, drr.data(), 2);
  const float * du = vgr->GetGradientU()->GetBufferPointer();
  const float * dv = vgr->GetGradientV()->GetBufferPointer();
  double        maxG = 0, maxErr = 0, sumI = 0;
  for (unsigned j = 1; j + 1 < n; ++j)
  {
    for (unsigned i = 1; i + 1 < n; ++i)
    {
      const double fu = 0.5 * (drr[j * n + i + 1] - drr[j * n + i - 1]);
      const double fv = 0.5 * (drr[(j + 1) * n + i] - drr[(j - 1) * n + i]);
      maxG = std::max(maxG, std::max(std::abs(fu), std::abs(fv)));
      maxErr = std::max(maxErr, std::max(std::abs(fu - du[j * n + i]), std::abs(fv - dv[j * n + i])));
      sumI += drr[j * n + i];
    }
  }
  ASSERT_GT(sumI, 0.0);
  ASSERT_GT(maxG, 1e-3);
  EXPECT_LT(maxErr, 0.03 * maxG) << "max |VGR - FD(DRR)| " << maxErr << " of max gradient " << maxG;
}

TEST(VolumeGradientRendering, OctreeSkippingGivesTheSameImageWithFewerSamples)
{
  auto ct = MakeCT(48, 1.0, VertebraHU);
  auto gv = MakeGradientVolume(ct, GradientVolumeFilter::ThresholdModeEnum::FractionOfVoxels, 0.05);
  auto view = MakeView(-20.0, 10.0, 80, 1.2);
  auto T = itk::spinereg::MakeRigidTransform(itk::Point<double, 3>(0.0), 0.05, 0.1, -0.1, 1.0, 2.0, -3.0);
  auto vgr = itk::VolumeGradientRenderingFilter::New();
  vgr->SetGradientVolume(gv);
  vgr->SetView(view);
  vgr->SetTransform(T);
  vgr->SetStepLength(0.7);
  vgr->UseOctreeOff();
  vgr->Update();
  Proj::Pointer u0 = vgr->GetGradientU();
  u0->DisconnectPipeline();
  const auto full = vgr->GetNumberOfSamples();
  vgr->UseOctreeOn();
  vgr->Update();
  const auto skipped = vgr->GetNumberOfSamples();
  const auto n = u0->GetLargestPossibleRegion().GetNumberOfPixels();
  double     maxAbs = 0;
  for (size_t k = 0; k < n; ++k)
  {
    maxAbs = std::max(maxAbs, std::abs(static_cast<double>(u0->GetBufferPointer()[k])));
    EXPECT_NEAR(u0->GetBufferPointer()[k], vgr->GetGradientU()->GetBufferPointer()[k], 1e-6);
  }
  EXPECT_GT(maxAbs, 1e-3);
  EXPECT_LT(skipped * 2, full) << skipped << " samples with the octree, " << full << " without";
  // Without bricks (BuildBricksOff: what VGC, NVGC and VRT prepare), the
  // same cells and distances skip the same samples and the dense gradient
  // gives the same image.
  auto plain = MakeGradientVolume(ct, GradientVolumeFilter::ThresholdModeEnum::FractionOfVoxels, 0.05, false);
  ASSERT_TRUE(gv->Octree.HasBricks());
  ASSERT_TRUE(plain->Octree.IsBuilt());
  ASSERT_FALSE(plain->Octree.HasBricks());
  EXPECT_LT(plain->Octree.GetMemorySize() * 4, gv->Octree.GetMemorySize());
  vgr->SetGradientVolume(plain);
  vgr->Update();
  EXPECT_GE(vgr->GetNumberOfSamples(), skipped); // it also samples occupied cells' all-zero trilinear cells
  for (size_t k = 0; k < n; ++k)
  {
    EXPECT_NEAR(u0->GetBufferPointer()[k], vgr->GetGradientU()->GetBufferPointer()[k], 1e-6);
  }
}

TEST(VolumeGradientRendering, GaussianSmoothMatchesTheDirectSumAtEveryEdge)
{
  // The direct form: normalised taps exp(-t^2 / 2 sigma^2), |t| <= ceil(3 sigma),
  // edges replicated, rows then columns; the fast one must give the same
  // floats, also on images narrower than the kernel.
  auto direct = [](std::vector<float> img, long nx, long ny, double sigma) {
    const int           rad = std::max(1, static_cast<int>(std::ceil(3.0 * sigma)));
    std::vector<double> k(2 * rad + 1);
    double              s = 0.0;
    for (int t = -rad; t <= rad; ++t)
    {
      s += (k[t + rad] = std::exp(-0.5 * t * t / (sigma * sigma)));
    }
    for (auto & v : k)
    {
      v /= s;
    }
    auto pass = [&](const std::vector<float> & in, bool alongRows) {
      std::vector<float> out(in.size());
      for (long j = 0; j < ny; ++j)
      {
        for (long i = 0; i < nx; ++i)
        {
          double a = 0.0;
          for (int t = -rad; t <= rad; ++t)
          {
            const long ii = alongRows ? std::min(std::max(i + t, 0L), nx - 1) : i;
            const long jj = alongRows ? j : std::min(std::max(j + t, 0L), ny - 1);
            a += k[t + rad] * in[jj * nx + ii];
          }
          out[j * nx + i] = static_cast<float>(a);
        }
      }
      return out;
    };
    return pass(pass(img, true), false);
  };
  unsigned seed = 7;
  for (const auto & sz : { std::array<long, 2>{ 1, 1 },
                           std::array<long, 2>{ 3, 2 },
                           std::array<long, 2>{ 5, 9 },
                           std::array<long, 2>{ 40, 31 } })
  {
    for (double sigma : { 0.4, 1.0, 1.7, 4.0 })
    {
      std::vector<float> img(sz[0] * sz[1]);
      for (auto & v : img)
      {
        seed = seed * 1664525u + 1013904223u;
        v = static_cast<float>(seed >> 8) / 16777216.0f - 0.5f;
      }
      img[0] = 5.0f; // a spike in the corner: the replicated edge matters
      const auto expected = direct(img, sz[0], sz[1], sigma);
      itk::spinereg::detail::GaussianSmooth2D(img.data(), sz[0], sz[1], sigma);
      for (size_t q = 0; q < img.size(); ++q)
      {
        ASSERT_EQ(img[q], expected[q]) << sz[0] << "x" << sz[1] << " sigma " << sigma << " pixel " << q;
      }
    }
  }
  // sigma <= 0 leaves the image alone
  std::vector<float> one = { 1.0f, 2.0f, 3.0f };
  itk::spinereg::detail::GaussianSmooth2D(one.data(), 3, 1, 0.0);
  EXPECT_EQ(one[1], 2.0f);
}

TEST(GradientImageSimilarity, AnalyticValues)
{
  std::vector<float> a(400), b(400), c(400);
  for (unsigned k = 0; k < 400; ++k)
  {
    a[k] = std::sin(0.1 * k);
    b[k] = std::cos(0.07 * k) + 0.2f * a[k];
    c[k] = -2.0f * a[k] + 1.0f;
  }
  using S = itk::spinereg::GradientSimilarityEnum;
  EXPECT_NEAR(
    itk::spinereg::ComputeGradientSimilarity(S::GradientCorrelation, a.data(), b.data(), a.data(), b.data(), 20, 20),
    1.0,
    1e-9);
  EXPECT_NEAR(itk::spinereg::NormalizedCrossCorrelation(a.data(), c.data(), 400), -1.0, 1e-9);
  EXPECT_NEAR(
    itk::spinereg::ComputeGradientSimilarity(S::GradientDifference, a.data(), b.data(), a.data(), b.data(), 20, 20),
    1.0,
    1e-9);
  EXPECT_NEAR(
    itk::spinereg::ComputeGradientSimilarity(S::PatternIntensity, a.data(), b.data(), a.data(), b.data(), 20, 20),
    1.0,
    1e-9);
  // a scaled copy is as good as the original for GD (least-squares scale)
  std::vector<float> a3(400), b3(400);
  for (unsigned k = 0; k < 400; ++k)
  {
    a3[k] = 3.0f * a[k];
    b3[k] = 3.0f * b[k];
  }
  EXPECT_NEAR(
    itk::spinereg::ComputeGradientSimilarity(S::GradientDifference, a3.data(), b3.data(), a.data(), b.data(), 20, 20),
    1.0,
    1e-6);
  // a mismatched pair is worse for all three
  for (S s : { S::GradientCorrelation, S::GradientDifference, S::PatternIntensity })
  {
    EXPECT_LT(itk::spinereg::ComputeGradientSimilarity(s, b.data(), a.data(), a.data(), b.data(), 20, 20), 0.9);
  }
  EXPECT_EQ(itk::spinereg::GradientSimilarityFromString("gd"), S::GradientDifference);
  EXPECT_THROW(itk::spinereg::GradientSimilarityFromString("mi"), itk::ExceptionObject);
}
