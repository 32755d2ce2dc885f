/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
// DRRImageFilter's 16-bit attenuation cache (integer HU) against its float
// cache: the same DRRs to float rounding, and the turn to float mid-stream.
#include "itkDRRImageFilter.h"
#include "itkSpineRegTypes.h"

#include "itkImageFileReader.h"
#include "itkImageFileWriter.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <random>
#include <string>
#include <unistd.h>

namespace
{
using CTImageType = itk::spinereg::CTImageType;
using ProjectionImageType = itk::spinereg::ProjectionImageType;
using FilterType = itk::DRRImageFilter<CTImageType>;
using ShortCTImageType = itk::Image<short, 3>;
using MethodEnum = itk::DRRImageFilterEnums::Method;

/** 40 x 36 x 44 voxels of 0.9 mm about the origin: air, and inside a box of
 * 30 x 26 x 34 voxels random integer HU in [-1200, 2500] (seeded). */
CTImageType::Pointer
makeIntegerCT()
{
  auto                   ct = CTImageType::New();
  CTImageType::SizeType  size = { { 40, 36, 44 } };
  CTImageType::IndexType start = { { 0, 0, 0 } };
  ct->SetRegions(CTImageType::RegionType(start, size));
  CTImageType::SpacingType spacing;
  spacing.Fill(0.9);
  ct->SetSpacing(spacing);
  CTImageType::PointType origin;
  for (unsigned a = 0; a < 3; ++a)
  {
    origin[a] = -0.45 * static_cast<double>(size[a] - 1);
  }
  ct->SetOrigin(origin);
  ct->Allocate();
  std::mt19937                       random(5);
  std::uniform_int_distribution<int> hu(-1200, 2500);
  float *                            p = ct->GetBufferPointer();
  for (unsigned z = 0; z < size[2]; ++z)
  {
    for (unsigned y = 0; y < size[1]; ++y)
    {
      for (unsigned x = 0; x < size[0]; ++x, ++p)
      {
        const bool inside = x >= 5 && x < 35 && y >= 5 && y < 31 && z >= 5 && z < 39;
        *p = inside ? static_cast<float>(hu(random)) : -1000.0f;
      }
    }
  }
  return ct;
}

/** A view along y through the centre whose rays miss the CT's corner voxels. */
itk::XRayViewGeometry
makeView(double gantryDeg)
{
  itk::XRayViewGeometry::CArmParameters p;
  p.SourceToIsocenterDistance = 400;
  p.SourceToDetectorDistance = 700;
  p.GantryAngleDegrees = gantryDeg;
  p.CranioCaudalAngleDegrees = 7.0;
  p.Isocenter.Fill(0.0);
  p.DetectorSize = { { 30, 30 } };
  p.DetectorSpacing[0] = 1.2;
  p.DetectorSpacing[1] = 1.2;
  return itk::XRayViewGeometry::FromCArm(p);
}

ProjectionImageType::Pointer
render(const CTImageType * ct, double gantryDeg, MethodEnum method, bool * compact)
{
  auto f = FilterType::New();
  f->SetInput(ct);
  f->SetView(makeView(gantryDeg));
  f->SetMethod(method);
  f->SetThreshold(-600.0);
  f->Update();
  *compact = f->GetAttenuationCacheIsCompact();
  return f->GetOutput();
}

/** Largest |a - b| relative to the largest |a|. */
double
relativeDifference(const ProjectionImageType * a, const ProjectionImageType * b)
{
  const size_t n = a->GetBufferedRegion().GetNumberOfPixels();
  double       diff = 0.0, scale = 0.0;
  for (size_t k = 0; k < n; ++k)
  {
    diff = std::max(diff, static_cast<double>(std::abs(a->GetBufferPointer()[k] - b->GetBufferPointer()[k])));
    scale = std::max(scale, static_cast<double>(std::abs(a->GetBufferPointer()[k])));
  }
  return diff / scale;
}

bool
bitwiseEqual(const ProjectionImageType * a, const ProjectionImageType * b)
{
  const size_t n = a->GetBufferedRegion().GetNumberOfPixels();
  return std::equal(a->GetBufferPointer(), a->GetBufferPointer() + n, b->GetBufferPointer());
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
      const auto drr = render(ct, gantry, method, &compact);
      const auto reference = render(wide, gantry, method, &wideCompact);
      EXPECT_TRUE(compact);
      EXPECT_FALSE(wideCompact);
      double peak = 0.0;
      for (size_t k = 0; k < 900; ++k)
      {
        peak = std::max(peak, static_cast<double>(reference->GetBufferPointer()[k]));
      }
      ASSERT_GT(peak, 1.0); // the box is seen
      // float mu rounds each voxel's value to 2^-24 relative; q is exact.
      EXPECT_LT(relativeDifference(reference, drr), 1e-6) << "gantry " << gantry;
    }
  }
  // A short CT holding the same HU: the same DRR bit for bit.
  auto sct = ShortCTImageType::New();
  sct->CopyInformation(ct);
  sct->SetRegions(ct->GetLargestPossibleRegion());
  sct->Allocate();
  std::copy(ct->GetBufferPointer(),
            ct->GetBufferPointer() + ct->GetBufferedRegion().GetNumberOfPixels(),
            sct->GetBufferPointer());
  auto sf = itk::DRRImageFilter<ShortCTImageType>::New();
  sf->SetInput(sct);
  sf->SetView(makeView(33.0));
  sf->SetThreshold(-600.0);
  sf->Update();
  bool compact = false;
  EXPECT_TRUE(sf->GetAttenuationCacheIsCompact());
  EXPECT_TRUE(bitwiseEqual(sf->GetOutput(), render(ct, 33.0, MethodEnum::Siddon, &compact)));
}

TEST(DRRImageFilter, StreamedCacheTurnsToFloatAtTheFirstFractionalHU)
{
  // Integer HU in every slice but the last, where one corner voxel is
  // fractional: streamed in pieces, the cache starts compact and turns to
  // float at the last piece, the slices before converted. The DRR is the one
  // of the whole CT in memory (float at once) bit for bit.
  auto ct = makeIntegerCT();
  ct->SetPixel({ { 39, 35, 43 } }, 12.5f);
  const std::string file =
    (std::filesystem::temp_directory_path() / ("spinereg_drr_compact_" + std::to_string(getpid()) + ".mha")).string();
  auto writer = itk::ImageFileWriter<CTImageType>::New();
  writer->SetInput(ct);
  writer->SetFileName(file);
  writer->UseCompressionOff();
  writer->Update();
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
    streamed->SetView(makeView(20.0));
    streamed->Update();
    EXPECT_LT(reader->GetOutput()->GetBufferedRegion().GetSize(2), 44u); // read in pieces
    EXPECT_FALSE(streamed->GetAttenuationCacheIsCompact());
    bool       compact = true;
    const auto whole = render(ct, 20.0, method, &compact);
    EXPECT_FALSE(compact);
    EXPECT_TRUE(bitwiseEqual(whole, streamed->GetOutput()));
  }
  std::remove(file.c_str());
}
