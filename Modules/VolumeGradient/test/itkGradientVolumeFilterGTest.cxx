/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkVolumeGradientMetricFixture.h"


using namespace vgtest;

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
