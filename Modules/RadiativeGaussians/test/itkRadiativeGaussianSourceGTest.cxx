/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkRadiativeGaussianSource.h"
#include "itkRadiativeGaussianKernels.h"
#include "itkSpineRegRigidPose.h"
#include "itkImageRegionConstIteratorWithIndex.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

namespace
{
using SourceType = itk::RadiativeGaussianSource;

itk::RadiativeGaussianSet
OneGaussian()
{
  itk::RadiativeGaussianSet           set;
  itk::RadiativeGaussianSet::Gaussian g;
  g.Density = 0.03;
  g.Center = { { 3.2, -1.7, 10.4 } };
  g.Quaternion = { { 0.9, 0.2, -0.3, 0.15 } };
  g.LogScale = { { std::log(4.0), std::log(2.0), std::log(1.5) } };
  set.AddGaussian(g);
  return set;
}

// An oblique grid: rotated direction, anisotropic spacing, non-zero origin.
SourceType::Pointer
ObliqueSource(const itk::RadiativeGaussianSet & set)
{
  auto source = SourceType::New();
  source->SetGaussians(set);
  SourceType::SizeType size;
  size[0] = 30;
  size[1] = 26;
  size[2] = 22;
  source->SetSize(size);
  SourceType::SpacingType spacing;
  spacing[0] = 0.9;
  spacing[1] = 1.1;
  spacing[2] = 1.3;
  source->SetSpacing(spacing);
  itk::spinereg::RigidTransformType::InputPointType c;
  c.Fill(0);
  const auto                R = itk::spinereg::MakeRigidTransform(c, 0.4, -0.25, 0.7, 0, 0, 0);
  SourceType::DirectionType D = R->GetMatrix();
  source->SetDirection(D);
  // Put the grid centre near the Gaussian.
  SourceType::PointType origin;
  for (int r = 0; r < 3; ++r)
  {
    double off = 0;
    for (int k = 0; k < 3; ++k)
    {
      off += D[r][k] * spacing[k] * (size[k] - 1) / 2.0;
    }
    const double centre[3] = { 3.2, -1.7, 10.4 }; // fixed, whatever the set
    origin[r] = centre[r] - off + 0.37;
  }
  source->SetOrigin(origin);
  return source;
}
} // namespace

TEST(RadiativeGaussianSource, MatchesClosedFormOnAnObliqueGrid)
{
  const auto set = OneGaussian();
  auto       source = ObliqueSource(set);
  source->SetCutoffSigma(20.0); // no culling: every voxel must match the closed form
  source->Update();
  auto image = source->GetOutput();
  EXPECT_EQ(image->GetDirection(), source->GetDirection());
  double                                                              maxErr = 0, maxVal = 0;
  itk::ImageRegionConstIteratorWithIndex<SourceType::OutputImageType> it(image, image->GetLargestPossibleRegion());
  for (; !it.IsAtEnd(); ++it)
  {
    SourceType::PointType x;
    image->TransformIndexToPhysicalPoint(it.GetIndex(), x);
    const double ref = set.Evaluate({ { x[0], x[1], x[2] } });
    maxErr = std::max(maxErr, std::abs(it.Get() - ref));
    maxVal = std::max(maxVal, ref);
  }
  EXPECT_GT(maxVal, 0.025); // the peak is inside the grid
  EXPECT_LT(maxErr, 1e-7);
}

TEST(RadiativeGaussianSource, CutoffDropsOnlyTheTail)
{
  auto set = OneGaussian();
  auto source = ObliqueSource(set);
  source->SetCutoffSigma(3.0);
  source->Update();
  auto image = source->GetOutput();
  // With culling, a voxel is either the exact value (within 3 sigma) or zero.
  const double                                                        tail = 0.03 * std::exp(-4.5);
  itk::ImageRegionConstIteratorWithIndex<SourceType::OutputImageType> it(image, image->GetLargestPossibleRegion());
  int                                                                 zeros = 0;
  for (; !it.IsAtEnd(); ++it)
  {
    SourceType::PointType x;
    image->TransformIndexToPhysicalPoint(it.GetIndex(), x);
    const double ref = set.Evaluate({ { x[0], x[1], x[2] } });
    if (it.Get() == 0.0f)
    {
      EXPECT_LE(ref, tail * (1 + 1e-6));
      ++zeros;
    }
    else
    {
      EXPECT_NEAR(it.Get(), ref, 1e-7);
    }
  }
  EXPECT_GT(zeros, 100);
  EXPECT_GT(source->GetNumberOfEvaluations(), 0u);
}

TEST(RadiativeGaussianSource, SameResultWithAnyNumberOfThreads)
{
  itk::RadiativeGaussianSet        set;
  std::mt19937                     rng(7);
  std::uniform_real_distribution<> u(-8, 8);
  for (int k = 0; k < 40; ++k)
  {
    itk::RadiativeGaussianSet::Gaussian g;
    g.Density = 0.01 + 0.001 * k;
    g.Center = { { 3.2 + u(rng), -1.7 + u(rng), 10.4 + u(rng) } };
    g.Quaternion = { { 1, u(rng) * 0.1, u(rng) * 0.1, 0.2 } };
    g.LogScale = { { 0.5, 0.2, 0.8 } };
    set.AddGaussian(g);
  }
  auto a = ObliqueSource(set);
  a->SetNumberOfWorkUnits(1);
  a->Update();
  auto b = ObliqueSource(set);
  b->SetNumberOfWorkUnits(7);
  b->Update();
  const auto   n = a->GetOutput()->GetBufferedRegion().GetNumberOfPixels();
  const float *pa = a->GetOutput()->GetBufferPointer(), *pb = b->GetOutput()->GetBufferPointer();
  for (size_t k = 0; k < n; ++k)
  {
    ASSERT_EQ(pa[k], pb[k]) << k;
  }
}

TEST(RadiativeGaussianSource, GradientMatchesFiniteDifferences)
{
  itk::RadiativeGaussianSet set = OneGaussian();
  auto                      g2 = set.GetGaussian(0);
  g2.Center[0] += 2.0;
  g2.Density = 0.02;
  g2.Quaternion = { { 0.7, -0.1, 0.5, 0.2 } };
  set.AddGaussian(g2);
  auto source = ObliqueSource(set);
  source->SetCutoffSigma(20.0);
  source->Update();
  // Loss = sum_k w_k v_k with fixed random weights: dL/dv = w.
  auto weights = SourceType::OutputImageType::New();
  weights->CopyInformation(source->GetOutput());
  weights->SetRegions(source->GetOutput()->GetLargestPossibleRegion());
  weights->Allocate();
  std::mt19937                     rng(11);
  std::uniform_real_distribution<> u(-1, 1);
  const auto                       n = weights->GetBufferedRegion().GetNumberOfPixels();
  for (size_t k = 0; k < n; ++k)
  {
    weights->GetBufferPointer()[k] = static_cast<float>(u(rng));
  }
  std::vector<double> grad;
  source->ComputeGradient(weights, grad);
  ASSERT_EQ(grad.size(), 22u);
  auto loss = [&](const itk::RadiativeGaussianSet & s) {
    auto src = ObliqueSource(s);
    src->SetCutoffSigma(20.0);
    src->Update();
    double       l = 0;
    const float *v = src->GetOutput()->GetBufferPointer(), *w = weights->GetBufferPointer();
    for (size_t k = 0; k < n; ++k)
    {
      l += static_cast<double>(w[k]) * v[k];
    }
    return l;
  };
  double scale = 0;
  for (double g : grad)
  {
    scale = std::max(scale, std::abs(g));
  }
  for (size_t k = 0; k < grad.size(); ++k)
  {
    auto         sp = set, sm = set;
    const double h = (k % 11 == 0) ? 1e-3 : 1e-3;
    sp.GetParameters()[k] += h;
    sm.GetParameters()[k] -= h;
    const double fd = (loss(sp) - loss(sm)) / (2 * h);
    EXPECT_NEAR(grad[k], fd, 2e-3 * scale) << "parameter " << k;
  }
}

TEST(RadiativeGaussianSource, BadInputThrows)
{
  auto                 set = OneGaussian();
  auto                 source = ObliqueSource(set);
  SourceType::SizeType size;
  size.Fill(0);
  source->SetSize(size);
  EXPECT_THROW(source->Update(), itk::ExceptionObject);
  auto degenerate = set;
  degenerate.GetParameters()[9] = std::log(1e-6);
  auto source2 = ObliqueSource(degenerate);
  EXPECT_THROW(source2->Update(), itk::ExceptionObject);
  auto                      source3 = ObliqueSource(set);
  SourceType::DirectionType D;
  D.Fill(0);
  D[0][0] = 1;
  D[1][0] = 1;
  D[2][2] = 1;
  source3->SetDirection(D);
  EXPECT_THROW(source3->Update(), itk::ExceptionObject);
}
