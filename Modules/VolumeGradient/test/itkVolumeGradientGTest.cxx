/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkBestNeighborOptimizerv4.h"
#include "itkGradientImageSimilarity.h"
#include "itkGradientVolumeFilter.h"
#include "itkSerialPopulationEvaluator.h"
#include "itkThreadPoolPopulationEvaluator.h"
#include "itkSpineRegRigidPose.h"
#include "itkVolumeGradientImageToImageMetric.h"
#include "itkVolumeGradientRenderingFilter.h"
#include "itkVolumeGradientTestHelpers.h"

#include "gtest/gtest.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <numeric>

using namespace vgtest;
using itk::GradientVolume;
using itk::GradientVolumeFilter;
using itk::VolumeGradientImageToImageMetric;

namespace
{
GradientVolume::Pointer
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

double
Blob(const itk::Point<double, 3> & p)
{
  // smooth bright Gaussian blob (HU) off-centre in air, so mu is ~0 at the
  // volume's faces and the DRR has no silhouette of the box
  const double r2 = (p[0] - 3) * (p[0] - 3) + (p[1] + 2) * (p[1] + 2) + (p[2] - 1) * (p[2] - 1);
  return -1000.0 + 2000.0 * std::exp(-r2 / (2.0 * 6.0 * 6.0));
}
} // namespace

TEST(GradientVolumeFilter, LinearRampGivesConstantGradient)
{
  const double a = 3.0, b = -2.0, c = 1.5; // HU per mm, physical axes
  auto         ct = MakeCT(20, 1.3, [&](const itk::Point<double, 3> & p) { return a * p[0] + b * p[1] + c * p[2]; });
  auto         gv = MakeGradientVolume(ct, GradientVolumeFilter::ThresholdModeEnum::Absolute, 0.0);
  const auto * g = gv->GradientImage.GetPointer();
  // mu = 0.02 (1 + HU/1000): grad mu = 2e-5 (a, b, c) in physical space.
  itk::Index<3> idx;
  unsigned      checked = 0;
  for (idx[2] = 1; idx[2] < 19; ++idx[2])
  {
    for (idx[1] = 1; idx[1] < 19; ++idx[1])
    {
      for (idx[0] = 1; idx[0] < 19; ++idx[0])
      {
        const auto v = g->GetPixel(idx);
        EXPECT_NEAR(v[0], 2e-5 * a, 1e-9);
        EXPECT_NEAR(v[1], 2e-5 * b, 1e-9);
        EXPECT_NEAR(v[2], 2e-5 * c, 1e-9);
        ++checked;
      }
    }
  }
  EXPECT_EQ(checked, 18u * 18u * 18u);
}

TEST(GradientVolumeFilter, SphereGradientIsRadial)
{
  itk::Point<double, 3> centre;
  centre[0] = 5.0;
  centre[1] = -3.0;
  centre[2] = 2.0;
  auto ct = MakeCT(
    32,
    1.0,
    [&](const itk::Point<double, 3> & p) { return 1000.0 * std::exp(-p.SquaredEuclideanDistanceTo(centre) / 50.0); },
    20,
    30,
    -15,
    centre);
  auto gv = MakeGradientVolume(ct, GradientVolumeFilter::ThresholdModeEnum::FractionOfMaximum, 0.2);
  ASSERT_GT(gv->Voxels.size(), 100u);
  for (const auto & v : gv->Voxels)
  {
    double r[3], dot = 0, nr = 0, ng = 0;
    for (unsigned d = 0; d < 3; ++d)
    {
      r[d] = v.Position[d] - centre[d];
      dot += r[d] * v.Gradient[d];
      nr += r[d] * r[d];
      ng += static_cast<double>(v.Gradient[d]) * v.Gradient[d];
    }
    // bright blob: the gradient points inwards, along -r
    EXPECT_LT(dot / std::sqrt(nr * ng), -0.995);
  }
}

TEST(GradientVolumeFilter, SparseFormsAgreeWithDenseGradient)
{
  auto         ct = MakeCT(24, 1.5, VertebraHU);
  auto         gv = MakeGradientVolume(ct, GradientVolumeFilter::ThresholdModeEnum::FractionOfVoxels, 0.1);
  const auto * g = gv->GradientImage.GetPointer();
  const auto   n = g->GetLargestPossibleRegion().GetNumberOfPixels();
  size_t       nonZero = 0;
  for (size_t k = 0; k < n; ++k)
  {
    nonZero += g->GetBufferPointer()[k].GetNorm() > 0 ? 1 : 0;
  }
  EXPECT_EQ(nonZero, gv->Voxels.size());
  EXPECT_NEAR(static_cast<double>(gv->Voxels.size()) / n, 0.1, 0.01);
  for (const auto & v : gv->Voxels)
  {
    itk::Point<double, 3> p;
    for (unsigned d = 0; d < 3; ++d)
    {
      p[d] = v.Position[d];
    }
    itk::Index<3> idx;
    ASSERT_TRUE(g->TransformPhysicalPointToIndex(p, idx));
    const auto dense = g->GetPixel(idx);
    for (unsigned d = 0; d < 3; ++d)
    {
      EXPECT_EQ(dense[d], v.Gradient[d]);
    }
    EXPECT_GE(dense.GetNorm(), gv->Threshold);
  }
  // Octree: an empty cell's one-voxel-grown box holds no non-zero voxel, and
  // every non-zero voxel's cell is occupied.
  const auto &  oct = gv->Octree;
  itk::Index<3> idx;
  unsigned      emptyCells = 0;
  for (idx[2] = 0; idx[2] < 24; ++idx[2])
  {
    for (idx[1] = 0; idx[1] < 24; ++idx[1])
    {
      for (idx[0] = 0; idx[0] < 24; ++idx[0])
      {
        const std::array<long, 3> i{ { idx[0], idx[1], idx[2] } };
        const bool                occupied = oct.IsOccupied(i);
        if (g->GetPixel(idx).GetNorm() > 0)
        {
          EXPECT_TRUE(occupied);
        }
        if (occupied)
        {
          continue;
        }
        // the voxel's empty cell: its box grown by one voxel is all zero
        const long                cs = oct.GetBaseBlockSize();
        const std::array<long, 3> lower{ { i[0] / cs * cs, i[1] / cs * cs, i[2] / cs * cs } };
        ++emptyCells;
        itk::Index<3> q;
        for (q[2] = std::max(0L, lower[2] - 1); q[2] <= std::min(23L, lower[2] + cs); ++q[2])
        {
          for (q[1] = std::max(0L, lower[1] - 1); q[1] <= std::min(23L, lower[1] + cs); ++q[1])
          {
            for (q[0] = std::max(0L, lower[0] - 1); q[0] <= std::min(23L, lower[0] + cs); ++q[0])
            {
              ASSERT_EQ(g->GetPixel(q).GetNorm(), 0.0f);
            }
          }
        }
      }
    }
  }
  EXPECT_GT(emptyCells, 0u);
  EXPECT_LT(gv->GetVoxelListMemorySize(), gv->DenseGradientMemorySize / 4);
  // The empty distance of every level-0 cell is the chessboard distance (in
  // cells) to the nearest occupied one, checked by brute force.
  const auto & cg = oct.GetCellGridSize();
  const long   bs = oct.GetBaseBlockSize();
  unsigned     far = 0;
  for (long z = 0; z < static_cast<long>(cg[2]); ++z)
  {
    for (long y = 0; y < static_cast<long>(cg[1]); ++y)
    {
      for (long x = 0; x < static_cast<long>(cg[0]); ++x)
      {
        long best = 255;
        for (long z2 = 0; z2 < static_cast<long>(cg[2]); ++z2)
        {
          for (long y2 = 0; y2 < static_cast<long>(cg[1]); ++y2)
          {
            for (long x2 = 0; x2 < static_cast<long>(cg[0]); ++x2)
            {
              if (oct.IsOccupied({ { x2 * bs, y2 * bs, z2 * bs } }))
              {
                best = std::min(best, std::max(std::abs(x - x2), std::max(std::abs(y - y2), std::abs(z - z2))));
              }
            }
          }
        }
        ASSERT_EQ(oct.EmptyDistance({ { x, y, z } }), static_cast<unsigned>(best)) << x << " " << y << " " << z;
        far += best > 1 ? 1 : 0;
      }
    }
  }
  EXPECT_GT(far, 0u); // some cells are more than one cell from the object
  // The bricks: every occupied cell's voxels grown by one on the upper side
  // (zero outside the volume), and the mask bit of a trilinear cell set
  // exactly where one of its 8 corners is non-zero.
  ASSERT_TRUE(oct.HasBricks());
  const long         be = bs + 1;
  unsigned           set = 0, clear = 0;
  itk::SizeValueType bricks = 0;
  for (long cz = 0; cz < static_cast<long>(cg[2]); ++cz)
  {
    for (long cy = 0; cy < static_cast<long>(cg[1]); ++cy)
    {
      for (long cx = 0; cx < static_cast<long>(cg[0]); ++cx)
      {
        const auto b = oct.BrickOfCell(static_cast<itk::SizeValueType>((cz * cg[1] + cy) * cg[0] + cx));
        ASSERT_EQ(b >= 0, oct.IsOccupied({ { cx * bs, cy * bs, cz * bs } }));
        if (b < 0)
        {
          continue;
        }
        ++bricks;
        const float *         brick = oct.GetBrick(b);
        const std::uint64_t * mask = oct.GetBrickMask(b);
        auto                  at = [&](long x, long y, long z) {
          itk::Index<3> q = { { x, y, z } };
          return x < 24 && y < 24 && z < 24 ? g->GetPixel(q) : itk::CovariantVector<float, 3>(0.0f);
        };
        for (long lz = 0; lz < be; ++lz)
        {
          for (long ly = 0; ly < be; ++ly)
          {
            for (long lx = 0; lx < be; ++lx)
            {
              const auto dense = at(cx * bs + lx, cy * bs + ly, cz * bs + lz);
              for (unsigned d = 0; d < 3; ++d)
              {
                ASSERT_EQ(brick[3 * ((lz * be + ly) * be + lx) + d], dense[d]);
              }
              if (lx == bs || ly == bs || lz == bs)
              {
                continue;
              }
              bool any = false;
              for (long c = 0; c < 8; ++c)
              {
                any =
                  any ||
                  at(cx * bs + lx + (c & 1), cy * bs + ly + ((c >> 1) & 1), cz * bs + lz + ((c >> 2) & 1)).GetNorm() >
                    0;
              }
              const long bit = (lz * bs + ly) * bs + lx;
              ASSERT_EQ(((mask[bit >> 6] >> (bit & 63)) & 1u) != 0, any) << cx << " " << cy << " " << cz;
              (any ? set : clear) += 1;
            }
          }
        }
      }
    }
  }
  EXPECT_EQ(bricks, oct.GetNumberOfBricks());
  // The non-zero index box is the significant voxels' box.
  std::array<long, 3> lo{ { 99, 99, 99 } }, hi{ { -1, -1, -1 } }, boxLo, boxHi;
  for (const auto & v : gv->Voxels)
  {
    itk::Point<double, 3> p;
    for (unsigned d = 0; d < 3; ++d)
    {
      p[d] = v.Position[d];
    }
    const auto vi = g->TransformPhysicalPointToIndex(p);
    for (unsigned d = 0; d < 3; ++d)
    {
      lo[d] = std::min<long>(lo[d], vi[d]);
      hi[d] = std::max<long>(hi[d], vi[d]);
    }
  }
  ASSERT_TRUE(oct.GetNonZeroIndexBox(boxLo, boxHi));
  EXPECT_EQ(boxLo, lo);
  EXPECT_EQ(boxHi, hi);
  EXPECT_GT(set, 0u);
  EXPECT_GT(clear, 0u);
}

TEST(GradientVolumeFilter, MaskRestrictsToOneLabel)
{
  auto ct = MakeCT(24, 1.5, VertebraHU);
  auto labels = itk::spinereg::LabelImageType::New();
  labels->CopyInformation(ct);
  labels->SetRegions(ct->GetLargestPossibleRegion());
  labels->Allocate();
  labels->FillBuffer(0);
  // label 22 on the lower half (index z < 8)
  itk::Index<3> idx;
  for (idx[2] = 0; idx[2] < 8; ++idx[2])
    for (idx[1] = 0; idx[1] < 24; ++idx[1])
      for (idx[0] = 0; idx[0] < 24; ++idx[0])
        labels->SetPixel(idx, 22);
  auto f = GradientVolumeFilter::New();
  f->SetInput(ct);
  f->SetMaskImage(labels);
  f->SetMaskLabel(22);
  f->SetMaskDilationRadius(1);
  f->SetThresholdMode(GradientVolumeFilter::ThresholdModeEnum::Absolute);
  f->SetThresholdValue(1e-6);
  f->Update();
  auto gv = f->GetGradientVolume();
  ASSERT_GT(gv->Voxels.size(), 0u);
  for (const auto & v : gv->Voxels)
  {
    itk::Point<double, 3> p;
    for (unsigned d = 0; d < 3; ++d)
      p[d] = v.Position[d];
    ASSERT_TRUE(ct->TransformPhysicalPointToIndex(p, idx));
    EXPECT_LE(idx[2], 8); // label rows 0..7 plus one voxel of dilation
  }
  f->SetMaskLabel(23);
  EXPECT_THROW(f->Update(), itk::ExceptionObject);
}

TEST(GradientVolumeFilter, BadInputThrows)
{
  auto ct = MakeCT(12, 1.0, [](const itk::Point<double, 3> &) { return 40.0; });
  auto f = GradientVolumeFilter::New();
  f->SetInput(ct);
  f->SetThresholdMode(GradientVolumeFilter::ThresholdModeEnum::Absolute);
  f->SetThresholdValue(1e-6);
  // constant CT: no gradient above the threshold
  EXPECT_THROW(f->Update(), itk::ExceptionObject);
  auto ct2 = MakeCT(12, 1.0, Blob);
  f->SetInput(ct2);
  f->SetThresholdValue(1.0); // far above any gradient
  EXPECT_THROW(f->Update(), itk::ExceptionObject);
  f->SetThresholdMode(GradientVolumeFilter::ThresholdModeEnum::FractionOfVoxels);
  f->SetThresholdValue(1.5);
  EXPECT_THROW(f->Update(), itk::ExceptionObject);
  ct2->GetBufferPointer()[5] = std::numeric_limits<float>::quiet_NaN();
  f->SetThresholdValue(0.1);
  EXPECT_THROW(f->Update(), itk::ExceptionObject);
}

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

namespace
{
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

const MetricFixture &
Fixture()
{
  static MetricFixture f;
  return f;
}
} // namespace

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

namespace
{
/** f(x) = sum_k w_k (x_k - c_k)^2, for the optimiser tests. */
class QuadraticMetric : public itk::ObjectToObjectMetricBaseTemplate<double>
{
public:
  using Self = QuadraticMetric;
  using Pointer = itk::SmartPointer<Self>;
  itkNewMacro(Self);
  ParametersType p{ 3 }, c{ 3 }, w{ 3 };
  QuadraticMetric()
  {
    p.Fill(0.0);
    c[0] = 3.0;
    c[1] = -40.0;
    c[2] = 0.7;
    w[0] = 1.0;
    w[1] = 0.01;
    w[2] = 100.0;
  }
  void
  Initialize() override
  {}
  MeasureType
  GetValue() const override
  {
    double s = 0;
    for (unsigned k = 0; k < 3; ++k)
      s += w[k] * (p[k] - c[k]) * (p[k] - c[k]);
    return s;
  }
  void
  GetDerivative(DerivativeType & d) const override
  {
    d.SetSize(3);
    for (unsigned k = 0; k < 3; ++k)
      d[k] = -2 * w[k] * (p[k] - c[k]);
  }
  void
  GetValueAndDerivative(MeasureType & v, DerivativeType & d) const override
  {
    v = GetValue();
    GetDerivative(d);
  }
  NumberOfParametersType
  GetNumberOfParameters() const override
  {
    return 3;
  }
  NumberOfParametersType
  GetNumberOfLocalParameters() const override
  {
    return 3;
  }
  void
  SetParameters(ParametersType & q) override
  {
    p = q;
  }
  const ParametersType &
  GetParameters() const override
  {
    return p;
  }
  bool
  HasLocalSupport() const override
  {
    return false;
  }
  void
  UpdateTransformParameters(const DerivativeType & d, ParametersValueType f) override
  {
    for (unsigned k = 0; k < 3; ++k)
      p[k] += f * d[k];
  }
};
} // namespace

namespace
{
// A best-neighbour optimiser on a QuadraticMetric's parameters with unit
// scales, an initial step of 1 and a final step of 1e-3, evaluating batches by f.
itk::BestNeighborOptimizerv4::Pointer
UnitStepOptimizer(QuadraticMetric * m, const itk::BestNeighborOptimizerv4::BatchEvaluatorType & f)
{
  auto                             opt = itk::BestNeighborOptimizerv4::New();
  itk::OptimizerParameters<double> scales(3);
  scales.Fill(1.0);
  opt->SetMetric(m);
  opt->SetScales(scales);
  opt->SetBatchEvaluator(f);
  opt->SetInitialStepLength(1.0);
  opt->SetMinimumStepLength(1e-3);
  return opt;
}
} // namespace

TEST(BestNeighborOptimizerv4, PatternMovesFollowADiagonalValley)
{
  // f = 0.1 (x0 + x1 - 20)^2 + 10 (x0 - x1)^2 + 10 x2^2: a narrow valley
  // along the diagonal x0 = x1, minimum at (10, 10, 0). Axis moves crawl down
  // it (a step above 0.4 along one axis climbs the valley's wall); the pattern moves follow it with far fewer
  // evaluations.
  auto valley = [](const itk::BestNeighborOptimizerv4::PopulationType & pop,
                   itk::BestNeighborOptimizerv4::ValuesType &           values) {
    values.resize(pop.size());
    for (size_t k = 0; k < pop.size(); ++k)
    {
      const double u = pop[k][0] + pop[k][1] - 20.0, v = pop[k][0] - pop[k][1];
      values[k] = 0.1 * u * u + 10.0 * v * v + 10.0 * pop[k][2] * pop[k][2];
    }
  };
  itk::SizeValueType evaluations[2];
  for (int pattern = 0; pattern < 2; ++pattern)
  {
    auto m = QuadraticMetric::New();
    auto opt = UnitStepOptimizer(m, valley);
    opt->SetMaximumNumberOfEvaluations(100000);
    opt->SetPatternMoves(pattern == 1);
    EXPECT_EQ(opt->GetPatternMoves(), pattern == 1);
    opt->StartOptimization();
    const auto & x = m->GetParameters();
    EXPECT_NEAR(x[0], 10.0, 0.05) << "pattern " << pattern;
    EXPECT_NEAR(x[1], 10.0, 0.05) << "pattern " << pattern;
    EXPECT_NEAR(x[2], 0.0, 1e-3) << "pattern " << pattern;
    EXPECT_EQ(opt->GetStopCondition(), itk::BestNeighborOptimizerv4::StopConditionEnum::MinimumStepReached);
    evaluations[pattern] = opt->GetNumberOfEvaluations();
  }
  EXPECT_LT(evaluations[1] * 3, evaluations[0])
    << evaluations[1] << " with pattern moves, " << evaluations[0] << " without";
}

TEST(BestNeighborOptimizerv4, PatternMovesStayFiniteAlongAnEndlessSlope)
{
  // f = -x0 - x1 + 10 x2^2 decreases without end along the diagonal (as a
  // single view's measure can along its rays): the pattern moves must not
  // double their way to an infinite position. Each is at most 64 initial
  // steps, so 2000 evaluations move the search a bounded, finite distance.
  auto slope = [](const itk::BestNeighborOptimizerv4::PopulationType & pop,
                  itk::BestNeighborOptimizerv4::ValuesType &           values) {
    values.resize(pop.size());
    for (size_t k = 0; k < pop.size(); ++k)
    {
      values[k] = -pop[k][0] - pop[k][1] + 10.0 * pop[k][2] * pop[k][2];
    }
  };
  auto m = QuadraticMetric::New();
  auto opt = UnitStepOptimizer(m, slope);
  opt->SetMaximumNumberOfEvaluations(2000);
  opt->SetPatternMoves(true);
  opt->StartOptimization();
  const auto & x = m->GetParameters();
  EXPECT_TRUE(std::isfinite(x[0]) && std::isfinite(x[1]) && std::isfinite(x[2]));
  EXPECT_GT(x[0] + x[1], 100.0); // it does follow the slope
  EXPECT_LT(x[0] + x[1], 2000.0 * 64.0 * 2.0);
  EXPECT_EQ(opt->GetStopCondition(), itk::BestNeighborOptimizerv4::StopConditionEnum::MaximumEvaluationsReached);
}

TEST(BestNeighborOptimizerv4, FindsTheMinimumWithScalesAndStepHalving)
{
  auto m = QuadraticMetric::New();
  auto opt = itk::BestNeighborOptimizerv4::New();
  opt->SetMetric(m);
  itk::OptimizerParameters<double> scales(3);
  scales[0] = 1.0;
  scales[1] = 0.1; // step 1 moves parameter 1 by 10
  scales[2] = 10.0;
  opt->SetScales(scales);
  opt->SetInitialStepLength(2.0);
  opt->SetMinimumStepLength(1e-4);
  opt->StartOptimization();
  const auto & x = m->GetParameters();
  EXPECT_NEAR(x[0], 3.0, 1e-3);
  EXPECT_NEAR(x[1], -40.0, 1e-2);
  EXPECT_NEAR(x[2], 0.7, 1e-4);
  EXPECT_EQ(opt->GetStopCondition(), itk::BestNeighborOptimizerv4::StopConditionEnum::MinimumStepReached);
  EXPECT_LT(opt->GetCurrentStepLength(), 1e-4);
  EXPECT_NEAR(opt->GetValue(), m->GetValue(), 1e-12);
  EXPECT_GT(opt->GetInitialValue(), opt->GetValue());
  // evaluation budget
  m->p.Fill(0.0);
  opt->SetMaximumNumberOfEvaluations(25);
  opt->StartOptimization();
  EXPECT_LE(opt->GetNumberOfEvaluations(), 25u);
  EXPECT_EQ(opt->GetStopCondition(), itk::BestNeighborOptimizerv4::StopConditionEnum::MaximumEvaluationsReached);
  // batch evaluator: same path as the serial one
  m->p.Fill(0.0);
  opt->SetMaximumNumberOfEvaluations(100000);
  size_t batches = 0;
  opt->SetBatchEvaluator(
    [&](const itk::BestNeighborOptimizerv4::PopulationType & pop, itk::BestNeighborOptimizerv4::ValuesType & values) {
      ++batches;
      auto q = QuadraticMetric::New();
      values.resize(pop.size());
      for (size_t k = 0; k < pop.size(); ++k)
      {
        auto pk = pop[k];
        q->SetParameters(pk);
        values[k] = q->GetValue();
      }
    });
  opt->StartOptimization();
  EXPECT_GT(batches, 10u);
  EXPECT_NEAR(m->GetParameters()[1], -40.0, 1e-2);
  // a PopulationEvaluator (SpineRegOptimizers) takes precedence
  auto q = QuadraticMetric::New();
  auto ev = itk::SerialPopulationEvaluator::New();
  ev->SetMetric(q);
  opt->SetPopulationEvaluator(ev);
  m->p.Fill(0.0);
  const size_t batchesBefore = batches;
  opt->StartOptimization();
  EXPECT_EQ(batches, batchesBefore);
  EXPECT_EQ(ev->GetNumberOfEvaluations(), opt->GetNumberOfEvaluations());
  EXPECT_NEAR(m->GetParameters()[2], 0.7, 1e-4);
}

TEST(BestNeighborOptimizerv4, ThreadPoolEvaluatorWithMetricClones)
{
  const auto & F = Fixture();
  auto         m = F.Metric(VolumeGradientImageToImageMetric::ModeEnum::VGC, 2);
  auto         p = m->GetParameters();
  p[4] += 2.0;
  m->SetParameters(p);
  auto ev = itk::ThreadPoolPopulationEvaluator::New();
  ev->SetNumberOfWorkUnits(2);
  ev->SetMetricFactory([&]() -> itk::ObjectToObjectMetricBase::Pointer {
    auto c = F.Metric(VolumeGradientImageToImageMetric::ModeEnum::VGC, 2);
    return c.GetPointer();
  });
  itk::OptimizerParameters<double> scales(6);
  for (unsigned k = 0; k < 3; ++k)
  {
    scales[k] = 180.0 / M_PI;
    scales[k + 3] = 1.0;
  }
  auto opt = itk::BestNeighborOptimizerv4::New();
  opt->SetMetric(m);
  opt->SetScales(scales);
  opt->SetPopulationEvaluator(ev);
  opt->SetInitialStepLength(1.0);
  opt->SetMinimumStepLength(0.1);
  opt->StartOptimization();
  EXPECT_NEAR(m->GetParameters()[4], F.truth->GetParameters()[4], 0.5);
  EXPECT_EQ(ev->GetNumberOfEvaluations(), opt->GetNumberOfEvaluations());
}

TEST(BestNeighborOptimizerv4, ThreadedNeighboursGiveTheSamePath)
{
  const auto &                     F = Fixture();
  itk::OptimizerParameters<double> scales(6);
  for (unsigned k = 0; k < 3; ++k)
  {
    scales[k] = 180.0 / M_PI;
    scales[k + 3] = 1.0;
  }
  std::vector<VolumeGradientImageToImageMetric::ParametersType> results;
  for (unsigned threads : { 1u, 2u, 3u })
  {
    auto m = F.Metric(VolumeGradientImageToImageMetric::ModeEnum::VGC, 2);
    auto p = m->GetParameters();
    p[3] += 3.0;
    p[1] += 0.05;
    m->SetParameters(p);
    auto opt = itk::BestNeighborOptimizerv4::New();
    opt->SetMetric(m);
    opt->SetScales(scales);
    opt->SetNumberOfWorkUnits(threads);
    opt->SetInitialStepLength(2.0);
    opt->SetMinimumStepLength(0.1);
    opt->StartOptimization();
    results.push_back(m->GetParameters());
  }
  for (unsigned k = 0; k < 6; ++k)
  {
    EXPECT_EQ(results[0][k], results[1][k]);
    EXPECT_EQ(results[0][k], results[2][k]);
  }
}
