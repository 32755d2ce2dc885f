/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
// DRRImageFilter's 16-bit attenuation cache (integer HU) against its float
// cache: the same DRRs to float rounding, the turn to float mid-stream, and
// the 16-bit CT's own fill against the float CT's.
#include "itkDRRTestHelpers.h"

#include "itkImageFileReader.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <random>
#include <string>
#include <vector>

using namespace drr_test;

namespace
{
using ShortCTImageType = itk::Image<short, 3>;

/** 40 x 36 x 44 voxels of 0.9 mm about the origin: air, and inside a box of
 * 30 x 26 x 34 voxels random integer HU in [-1200, 2500] (seeded). */
CTImageType::Pointer
makeIntegerCT()
{
  const double                       spacing[3] = { 0.9, 0.9, 0.9 };
  auto                               ct = makeCT(40, 36, 44, spacing, pt(-0.45 * 39, -0.45 * 35, -0.45 * 43));
  std::mt19937                       random(5);
  std::uniform_int_distribution<int> hu(-1200, 2500);
  const int                          lo[3] = { 5, 5, 5 }, hi[3] = { 35, 31, 39 };
  for (int z = lo[2]; z < hi[2]; ++z)
  {
    for (int y = lo[1]; y < hi[1]; ++y)
    {
      for (int x = lo[0]; x < hi[0]; ++x)
      {
        ct->SetPixel({ { x, y, z } }, static_cast<float>(hu(random)));
      }
    }
  }
  return ct;
}

/** The same HU (integers) in a 16-bit CT of the same geometry. */
ShortCTImageType::Pointer
toShortCT(const CTImageType * ct)
{
  auto sct = ShortCTImageType::New();
  sct->CopyInformation(ct);
  sct->SetRegions(ct->GetLargestPossibleRegion());
  sct->Allocate();
  std::copy(ct->GetBufferPointer(),
            ct->GetBufferPointer() + ct->GetBufferedRegion().GetNumberOfPixels(),
            sct->GetBufferPointer());
  return sct;
}

/** A view through the centre (source 400 mm from it, detector 700 mm from
 * the source) whose rays miss the CT's corner voxels. */
XRayViewGeometry
compactView(double gantryDeg)
{
  XRayViewGeometry::CArmParameters p;
  p.SourceToIsocenterDistance = 400;
  p.SourceToDetectorDistance = 700;
  p.GantryAngleDegrees = gantryDeg;
  p.CranioCaudalAngleDegrees = 7.0;
  p.Isocenter.Fill(0.0);
  p.DetectorSize = { { 30, 30 } };
  p.DetectorSpacing[0] = 1.2;
  p.DetectorSpacing[1] = 1.2;
  return XRayViewGeometry::FromCArm(p);
}

ProjectionImageType::Pointer
renderWithThreshold(const CTImageType * ct,
                    double              gantryDeg,
                    MethodEnum          method,
                    bool *              compact,
                    bool *              runningSums = nullptr)
{
  auto f = FilterType::New();
  f->SetInput(ct);
  f->SetView(compactView(gantryDeg));
  f->SetMethod(method);
  f->SetThreshold(-600.0);
  f->Update();
  *compact = f->GetAttenuationCacheIsCompact();
  if (runningSums)
  {
    *runningSums = f->GetAttenuationCacheIsRunningSums();
  }
  return f->GetOutput();
}
} // namespace

TEST(DRRImageFilter, IntegerHUCacheIsCompactAndGivesTheFloatCachesDRR)
{
  auto ct = makeIntegerCT();
  // The same CT with one corner voxel (no ray meets it) out of the 16-bit
  // range: the cache is float mu there.
  auto wide = makeIntegerCT();
  wide->SetPixel({ { 0, 0, 0 } }, 70000.0f);
  for (const MethodEnum method : { MethodEnum::Siddon, MethodEnum::Trilinear })
  {
    for (const double gantry : { 0.0, 90.0, 33.0 })
    {
      bool       compact = false, wideCompact = true;
      const auto drr = renderWithThreshold(ct, gantry, method, &compact);
      const auto reference = renderWithThreshold(wide, gantry, method, &wideCompact);
      EXPECT_TRUE(compact);
      EXPECT_FALSE(wideCompact);
      ASSERT_GT(maxAbs(reference), 1.0); // the box is seen
      // float mu rounds each voxel's value to 2^-24 relative; q is exact.
      EXPECT_LT(maxAbsDiff(reference, drr) / maxAbs(reference), 1e-6) << "gantry " << gantry;
    }
  }
  // A short CT holding the same HU: the same DRR bit for bit.
  auto sct = toShortCT(ct);
  auto sf = itk::DRRImageFilter<ShortCTImageType>::New();
  sf->SetInput(sct);
  sf->SetView(compactView(33.0));
  sf->SetThreshold(-600.0);
  sf->Update();
  bool compact = false;
  EXPECT_TRUE(sf->GetAttenuationCacheIsCompact());
  EXPECT_TRUE(bitwiseEqual(sf->GetOutput(), renderWithThreshold(ct, 33.0, MethodEnum::Siddon, &compact)));
}

TEST(DRRImageFilter, RunningSumCacheGivesThePlainCompactCachesDRRBitForBit)
{
  // HU up to 3095 (q <= 4095): Siddon's compact cache is held as running
  // sums. One corner voxel (no ray meets it) at 3096 HU keeps it plain. The
  // DRRs are the same bit for bit, through both walks (the slab walk at
  // gantry 0 and 90, mostly the voxel walk at 33); trilinear reads the values.
  auto ct = makeIntegerCT();
  ct->SetPixel({ { 20, 18, 22 } }, 3095.0f);
  auto plain = makeIntegerCT();
  plain->SetPixel({ { 20, 18, 22 } }, 3095.0f);
  plain->SetPixel({ { 0, 0, 0 } }, 3096.0f);
  for (const MethodEnum method : { MethodEnum::Siddon, MethodEnum::Trilinear })
  {
    for (const double gantry : { 0.0, 90.0, 33.0 })
    {
      bool       compact = false, plainCompact = false, running = false, plainRunning = true;
      const auto drr = renderWithThreshold(ct, gantry, method, &compact, &running);
      const auto reference = renderWithThreshold(plain, gantry, method, &plainCompact, &plainRunning);
      EXPECT_TRUE(compact);
      EXPECT_TRUE(plainCompact);
      EXPECT_EQ(running, method == MethodEnum::Siddon);
      EXPECT_FALSE(plainRunning);
      ASSERT_GT(maxAbs(reference), 1.0);
      EXPECT_TRUE(bitwiseEqual(drr, reference)) << "gantry " << gantry;
    }
  }
  // One filter switching method turns the cache into what each method
  // reads, in place: the DRRs of filters that used only one method.
  bool       compact = false;
  const auto siddon = renderWithThreshold(ct, 0.0, MethodEnum::Siddon, &compact);
  const auto trilinear = renderWithThreshold(ct, 0.0, MethodEnum::Trilinear, &compact);
  auto       f = FilterType::New();
  f->SetInput(ct);
  f->SetView(compactView(0.0));
  f->SetThreshold(-600.0);
  for (const MethodEnum method :
       { MethodEnum::Siddon, MethodEnum::Trilinear, MethodEnum::Siddon, MethodEnum::Trilinear })
  {
    f->SetMethod(method);
    f->Update();
    const bool isSiddon = method == MethodEnum::Siddon;
    EXPECT_EQ(f->GetAttenuationCacheIsRunningSums(), isSiddon);
    EXPECT_TRUE(bitwiseEqual(f->GetOutput(), isSiddon ? siddon : trilinear)) << method;
  }
}

TEST(DRRImageFilter, StreamedCacheTurnsToFloatAtTheFirstFractionalHU)
{
  // Integer HU in every slice but the last, where one corner voxel is
  // fractional: streamed in pieces, the cache starts compact and turns to
  // float at the last piece, the slices before converted. The DRR is the one
  // of the whole CT in memory (float at once) bit for bit.
  auto ct = makeIntegerCT();
  ct->SetPixel({ { 39, 35, 43 } }, 12.5f);
  const std::string file = writeTemporaryMetaImage(ct, "compact");
  for (const MethodEnum method : { MethodEnum::Siddon, MethodEnum::Trilinear })
  {
    auto reader = itk::ImageFileReader<CTImageType>::New();
    reader->SetFileName(file);
    auto streamed = FilterType::New();
    streamed->SetInput(reader->GetOutput());
    streamed->StreamInputOn();
    streamed->SetBlockSize(4);
    streamed->SetMethod(method);
    streamed->SetThreshold(-600.0);
    streamed->SetView(compactView(20.0));
    streamed->Update();
    EXPECT_LT(reader->GetOutput()->GetBufferedRegion().GetSize(2), 44u); // read in pieces
    EXPECT_FALSE(streamed->GetAttenuationCacheIsCompact());
    bool       compact = true;
    const auto whole = renderWithThreshold(ct, 20.0, method, &compact);
    EXPECT_FALSE(compact);
    EXPECT_TRUE(bitwiseEqual(whole, streamed->GetOutput()));
  }
  std::remove(file.c_str());
}

TEST(DRRImageFilter, ShortCTFillsTheCompactCacheAsTheFloatCTBitForBit)
{
  // The 16-bit fill (tiles transposed in registers where the cache's fastest
  // axis is y, rows where it is x, a plain loop otherwise and at the block
  // edges) against the float CT's fill of the same HU: the same block flags
  // and the same DRRs bit for bit, for each fastest axis (views along y and
  // x, and along the CT's z through its direction), block sizes that do and
  // do not give full 8 x 8 tiles, with and without a threshold.
  for (const bool alongZ : { false, true })
  {
    auto ct = makeIntegerCT();
    if (alongZ)
    {
      ct->SetDirection(rotation(itk::Math::pi_over_2, 0.0, 0.0));
    }
    auto sct = toShortCT(ct);
    for (const double gantry : alongZ ? std::vector<double>{ 0.0 } : std::vector<double>{ 0.0, 90.0 })
    {
      for (const unsigned block : { 8u, 5u, 3u })
      {
        for (const bool threshold : { true, false })
        {
          for (const MethodEnum method : { MethodEnum::Siddon, MethodEnum::Trilinear })
          {
            auto sf = itk::DRRImageFilter<ShortCTImageType>::New();
            auto ff = FilterType::New();
            sf->SetInput(sct);
            ff->SetInput(ct);
            sf->SetView(compactView(gantry));
            ff->SetView(compactView(gantry));
            sf->SetBlockSize(block);
            ff->SetBlockSize(block);
            sf->SetMethod(method);
            ff->SetMethod(method);
            if (threshold)
            {
              sf->SetThreshold(-600.0);
              ff->SetThreshold(-600.0);
            }
            sf->Update();
            ff->Update();
            const std::string what = "along z " + std::to_string(alongZ) + ", gantry " + std::to_string(gantry) +
                                     ", block " + std::to_string(block) + ", threshold " + std::to_string(threshold);
            EXPECT_EQ(sf->GetPreferredMemoryAxis(compactView(gantry)), alongZ ? 2u : (gantry == 0.0 ? 1u : 0u)) << what;
            EXPECT_TRUE(sf->GetAttenuationCacheIsCompact()) << what;
            EXPECT_TRUE(ff->GetAttenuationCacheIsCompact()) << what;
            EXPECT_EQ(sf->GetEmptyBlockFraction(), ff->GetEmptyBlockFraction()) << what;
            if (block == 3u)
            {
              EXPECT_GT(sf->GetEmptyBlockFraction(), 0.0) << what; // air blocks are skipped
            }
            ASSERT_GT(maxAbs(ff->GetOutput()), 1.0) << what;
            EXPECT_TRUE(bitwiseEqual(sf->GetOutput(), ff->GetOutput())) << what;
          }
        }
      }
    }
  }
}
