/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
// The fast paths of DRRImageFilter change no bit: empty-space skipping,
// several views in one pass (RenderDRRs) and a streamed CT.
#include "itkDRRTestHelpers.h"
#include "itkSpineRegDRR.h"

#include "itkEuler3DTransform.h"
#include "itkImageFileReader.h"

#include <cstdio>
#include <set>
#include <vector>

using namespace drr_test;

TEST(DRRImageFilter, EmptySpaceSkippingChangesNoBit)
{
  auto                                ct = makeSkippingCT();
  const PointType                     centre = pt(0, 0, 0);
  const std::vector<XRayViewGeometry> views = { makeView(centre, 0, 0, 36, 0.9),
                                                makeView(centre, 37, 11, 36, 0.9),
                                                makeView(centre, 90, -20, 36, 0.9),
                                                makeView(centre, 200, 70, 36, 0.9) };
  for (const MethodEnum method : { MethodEnum::Siddon, MethodEnum::Trilinear })
  {
    for (size_t k = 0; k < views.size(); ++k)
    {
      auto plain = FilterType::New();
      plain->SetInput(ct);
      plain->SetView(views[k]);
      plain->SetMethod(method);
      plain->EmptySpaceSkippingOff();
      plain->Update();
      EXPECT_EQ(plain->GetEmptyBlockFraction(), 0.0);
      ASSERT_GT(maxAbs(plain->GetOutput()), 0.5);
      for (const unsigned block : { 1u, 2u, 3u, 8u })
      {
        auto skipping = FilterType::New();
        skipping->SetInput(ct);
        skipping->SetView(views[k]);
        skipping->SetMethod(method);
        skipping->SetBlockSize(block);
        skipping->Update();
        // The blocks next to non-empty ones count as non-empty: few are left at 8^3.
        EXPECT_GT(skipping->GetEmptyBlockFraction(), block < 8 ? 0.2 : 0.02) << "block " << block;
        EXPECT_TRUE(bitwiseEqual(plain->GetOutput(), skipping->GetOutput()))
          << "view " << k << ", block " << block << ", method " << method << ": max |diff| "
          << maxAbsDiff(plain->GetOutput(), skipping->GetOutput());
      }
    }
  }
}

TEST(DRRImageFilter, RenderDRRsEqualsOneFilterPerViewBitForBit)
{
  auto            ct = makeSkippingCT();
  const PointType centre = pt(0, 0, 0);
  // Views that prefer different memory layouts, in an order the call regroups.
  const std::vector<XRayViewGeometry> views = { makeView(centre, 90, 0, 30, 1.0),  makeView(centre, 0, 0, 30, 1.0),
                                                makeView(centre, 0, 80, 24, 1.2),  makeView(centre, 95, 5, 30, 1.0),
                                                makeView(centre, 10, -5, 28, 1.0), makeView(centre, 180, 85, 30, 1.0) };
  auto                                rigid = itk::Euler3DTransform<double>::New();
  rigid->SetRotation(0.05, -0.03, 0.1);
  auto offset = rigid->GetOffset();
  offset[0] = 1.5;
  offset[2] = -2.0;
  rigid->SetOffset(offset);
  itk::spinereg::DRROptions options;
  options.UseThreshold = true;
  options.Threshold = -500.0;
  options.MuWater = 0.021;
  for (const MethodEnum method : { MethodEnum::Siddon, MethodEnum::Trilinear })
  {
    options.Method = method;
    const auto many = itk::spinereg::RenderDRRs(ct, views, rigid, options);
    ASSERT_EQ(many.size(), views.size());
    std::set<unsigned> axes;
    for (size_t k = 0; k < views.size(); ++k)
    {
      auto one = FilterType::New();
      one->SetInput(ct);
      one->SetView(views[k]);
      one->SetTransform(rigid);
      one->SetMethod(method);
      one->SetThreshold(options.Threshold);
      one->SetMuWater(options.MuWater);
      axes.insert(one->GetPreferredMemoryAxis(views[k]));
      one->Update();
      ASSERT_GT(maxAbs(one->GetOutput()), 0.5);
      EXPECT_TRUE(bitwiseEqual(one->GetOutput(), many[k])) << "view " << k << ", method " << method;
      EXPECT_FALSE(k > 0 && bitwiseEqual(many[k - 1], many[k])) << "views " << k - 1 << " and " << k << " alike";
    }
    EXPECT_EQ(axes.size(), 3u) << "the views should prefer all three layouts";
  }
  EXPECT_TRUE(itk::spinereg::RenderDRRs(ct, {}, nullptr).empty());
  EXPECT_THROW(itk::spinereg::RenderDRRs(static_cast<const CTImageType *>(nullptr), views, nullptr),
               itk::ExceptionObject);
}

TEST(DRRImageFilter, StreamedInputEqualsTheWholeCTBitForBit)
{
  // An uncompressed MetaImage read a few slabs at a time while the cache is
  // built: the same DRRs as from the CT in memory, for views of different
  // layouts, and the cache kept between views of one layout.
  auto                                ct = makeSkippingCT();
  const std::string                   file = writeTemporaryMetaImage(ct, "stream");
  const PointType                     centre = pt(0, 0, 0);
  const std::vector<XRayViewGeometry> views = { makeView(centre, 0, 0, 30, 1.0),
                                                makeView(centre, 90, 10, 30, 1.0),
                                                makeView(centre, 5, -10, 26, 1.1) };
  for (const unsigned block : { 2u, 8u })
  {
    auto reader = itk::ImageFileReader<CTImageType>::New();
    reader->SetFileName(file);
    auto streamed = FilterType::New();
    streamed->SetInput(reader->GetOutput());
    streamed->StreamInputOn();
    streamed->SetBlockSize(block);
    streamed->SetThreshold(-900.0);
    for (const auto & view : views)
    {
      streamed->SetView(view);
      streamed->Update();
      // The reader never held the whole CT.
      EXPECT_LT(reader->GetOutput()->GetBufferedRegion().GetSize(2), ct->GetLargestPossibleRegion().GetSize(2));
      auto whole = FilterType::New();
      whole->SetInput(ct);
      whole->SetView(view);
      whole->SetBlockSize(block);
      whole->SetThreshold(-900.0);
      whole->Update();
      ASSERT_GT(maxAbs(whole->GetOutput()), 0.5);
      EXPECT_TRUE(bitwiseEqual(whole->GetOutput(), streamed->GetOutput())) << "block " << block;
    }
  }
  // RenderDRRs with StreamInput on a fresh reader: the same again.
  auto reader = itk::ImageFileReader<CTImageType>::New();
  reader->SetFileName(file);
  itk::spinereg::DRROptions options;
  options.StreamInput = true;
  const auto streamedMany = itk::spinereg::RenderDRRs(reader->GetOutput(), views, nullptr, options);
  const auto wholeMany = itk::spinereg::RenderDRRs(ct, views, nullptr, itk::spinereg::DRROptions());
  for (size_t k = 0; k < views.size(); ++k)
  {
    EXPECT_TRUE(bitwiseEqual(wholeMany[k], streamedMany[k])) << "view " << k;
  }
  std::remove(file.c_str());
}
