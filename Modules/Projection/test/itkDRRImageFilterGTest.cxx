/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
// DRRImageFilter as a pipeline filter: output geometry, lazy inputs, threads
// and caching, thresholds, the helpers, progress and bad input.
#include "itkDRRTestHelpers.h"
#include "itkSpineRegDRR.h"

#include "itkBSplineTransform.h"
#include "itkCommand.h"
#include "itkImageFileReader.h"

#include <cstdio>
#include <limits>

using namespace drr_test;

TEST(DRRImageFilter, OutputGeometryIsTheView)
{
  const double     sp[3] = { 1, 1, 1 };
  auto             ct = makeCT(8, 8, 8, sp, pt(0, 0, 0));
  XRayViewGeometry view = makeView(pt(3.5, 3.5, 3.5), 0, 0, 20, 0.7);
  auto             drr = render(ct, view, MethodEnum::Siddon);
  EXPECT_EQ(drr->GetLargestPossibleRegion().GetSize()[0], 20u);
  EXPECT_EQ(drr->GetLargestPossibleRegion().GetSize()[1], 20u);
  EXPECT_DOUBLE_EQ(drr->GetSpacing()[0], 0.7);
  EXPECT_DOUBLE_EQ(drr->GetOrigin()[0], 0.0);
  EXPECT_DOUBLE_EQ(drr->GetDirection()(0, 1), 0.0);
  EXPECT_DOUBLE_EQ(maxAbs(drr), 0.0) << "an all-air CT gives a zero DRR";
}

TEST(DRRImageFilter, RendersFromALazyReaderInAPipeline)
{
  // reader -> DRRImageFilter -> Update(), the reader not updated first: the
  // input checks must wait for the reader's header (VerifyInputInformation).
  const double sp[3] = { 1, 1, 1 };
  auto         ct = makeCT(8, 8, 8, sp, pt(0, 0, 0));
  ct->FillBuffer(1000.0f);
  const std::string file = writeTemporaryMetaImage(ct, "lazy");
  auto              reader = itk::ImageFileReader<CTImageType>::New();
  reader->SetFileName(file);
  auto filter = FilterType::New();
  filter->SetInput(reader->GetOutput());
  filter->SetView(makeView(pt(3.5, 3.5, 3.5), 0, 0, 16, 0.7));
  filter->SetMethod(MethodEnum::Siddon);
  EXPECT_NO_THROW(filter->Update());
  std::remove(file.c_str());
  auto direct = render(ct, makeView(pt(3.5, 3.5, 3.5), 0, 0, 16, 0.7), MethodEnum::Siddon);
  EXPECT_GT(maxAbs(filter->GetOutput()), 0.0);
  EXPECT_DOUBLE_EQ(maxAbs(filter->GetOutput()), maxAbs(direct));
  // An empty image still fails, with the filter's message.
  auto empty = CTImageType::New();
  auto f2 = FilterType::New();
  f2->SetInput(empty);
  f2->SetView(makeView(pt(3.5, 3.5, 3.5), 0, 0, 16, 0.7));
  EXPECT_THROW(f2->Update(), itk::ExceptionObject);
}

TEST(DRRImageFilter, DeterministicAcrossThreadsAndCached)
{
  const PointType  centre = pt(2, 3, 4);
  auto             ct = makeSphereCT(centre, 6.0, 700.0f, 0.6, 48);
  XRayViewGeometry view = makeView(centre, 10, 0, 40, 0.6);
  auto             f = FilterType::New();
  f->SetInput(ct);
  f->SetView(view);
  f->SetNumberOfWorkUnits(1);
  f->Update();
  ProjectionImageType::Pointer one = f->GetOutput();
  one->DisconnectPipeline();
  EXPECT_GT(f->GetEmptyBlockFraction(), 0.0);
  EXPECT_EQ(f->GetNumberOfIntersectingRays(), 40u * 40u);

  f->SetNumberOfWorkUnits(7);
  f->Update();
  double mean = 0;
  EXPECT_EQ(maxAbsDiff(one, f->GetOutput(), &mean), 0.0) << "result independent of the number of threads";

  // Block size changes only the skipping, not the result.
  f->SetBlockSize(3);
  f->Update();
  EXPECT_EQ(maxAbsDiff(one, f->GetOutput()), 0.0);

  // MuWater scales the result linearly (the cache is rebuilt).
  f->SetMuWater(0.04);
  f->Update();
  for (size_t k = 0; k < 40 * 40; ++k)
  {
    ASSERT_NEAR(f->GetOutput()->GetBufferPointer()[k], 2.0 * one->GetBufferPointer()[k], 1e-5);
  }
  // A change of the CT (Modified()) invalidates the cache.
  f->SetMuWater(0.02);
  ct->FillBuffer(-1000.0f);
  ct->Modified();
  f->Update();
  EXPECT_EQ(maxAbs(f->GetOutput()), 0.0);
}

TEST(DRRImageFilter, ThresholdRemovesLowDensity)
{
  const double sp[3] = { 1, 1, 1 };
  auto         ct = makeCT(20, 20, 20, sp, pt(0, 0, 0));
  const int    a0[3] = { 2, 2, 2 }, a1[3] = { 17, 17, 17 };
  fillBox(ct, a0, a1, 0.0f); // water, mu 0.02
  const int b0[3] = { 8, 8, 8 }, b1[3] = { 11, 11, 11 };
  fillBox(ct, b0, b1, 1000.0f); // bone-like, mu 0.04
  XRayViewGeometry view = makeView(pt(9.5, 9.5, 9.5), 0, 0, 20, 1.0);
  auto             f = FilterType::New();
  f->SetInput(ct);
  f->SetView(view);
  f->SetThreshold(200.0);
  f->Update();
  // Only the bone cube is left: the central ray crosses 4 voxels (y axis) of mu 0.04.
  const double centreValue = f->GetOutput()->GetPixel({ { 10, 10 } });
  EXPECT_NEAR(centreValue,
              4.0 * 0.04 * view.GetDetectorPoint(10, 10).EuclideanDistanceTo(view.GetSource()) /
                std::abs(view.GetDetectorPoint(10, 10)[1] - view.GetSource()[1]),
              1e-4);
  f->RemoveThreshold();
  f->Update();
  EXPECT_GT(f->GetOutput()->GetPixel({ { 10, 10 } }), centreValue + 0.2);
}

TEST(DRRImageFilter, ShortInputAndRenderDRRHelperAgree)
{
  using ShortCT = itk::Image<short, 3>;
  const PointType centre = pt(0, 0, 0);
  auto            ct = makeSphereCT(centre, 7.0, 900.0f, 0.7, 24);
  auto            sct = ShortCT::New();
  sct->CopyInformation(ct);
  sct->SetRegions(ct->GetLargestPossibleRegion());
  sct->Allocate();
  for (size_t k = 0; k < 24 * 24 * 24; ++k)
  {
    const float v = std::round(ct->GetBufferPointer()[k]);
    ct->GetBufferPointer()[k] = v;
    sct->GetBufferPointer()[k] = static_cast<short>(v);
  }
  XRayViewGeometry view = makeView(centre, 45, 0, 24, 0.8);
  auto             sf = itk::DRRImageFilter<ShortCT>::New();
  sf->SetInput(sct);
  sf->SetView(view);
  sf->Update();
  itk::spinereg::DRROptions options;
  options.NumberOfThreads = 2;
  auto viaHelper = itk::spinereg::RenderDRR(ct, view, nullptr, options);
  EXPECT_EQ(maxAbsDiff(sf->GetOutput(), viaHelper), 0.0);
  EXPECT_GT(maxAbs(viaHelper), 0.5);
  EXPECT_EQ(itk::spinereg::DRRMethodFromString("Trilinear"), MethodEnum::Trilinear);
  EXPECT_THROW(itk::spinereg::DRRMethodFromString("exact"), itk::ExceptionObject);
  options.Step = -1.0;
  EXPECT_THROW(itk::spinereg::RenderDRR(ct, view, nullptr, options), itk::ExceptionObject);
  EXPECT_THROW(itk::spinereg::RenderDRR(nullptr, view, nullptr, itk::spinereg::DRROptions()), itk::ExceptionObject);
}

TEST(DRRImageFilter, ReportsProgress)
{
  const double sp[3] = { 1, 1, 1 };
  auto         ct = makeCT(10, 10, 10, sp, pt(0, 0, 0));
  auto         f = FilterType::New();
  f->SetInput(ct);
  f->SetView(makeView(pt(4.5, 4.5, 4.5), 0, 0, 32, 0.5));
  int  events = 0;
  auto cmd = itk::CStyleCommand::New();
  cmd->SetClientData(&events);
  cmd->SetCallback([](itk::Object *, const itk::EventObject &, void * data) { ++*static_cast<int *>(data); });
  f->AddObserver(itk::ProgressEvent(), cmd);
  f->Update();
  EXPECT_GE(events, 2);
  EXPECT_FLOAT_EQ(f->GetProgress(), 1.0f);
}

TEST(DRRImageFilter, BadInputThrows)
{
  const double           sp[3] = { 1, 1, 1 };
  auto                   ct = makeCT(10, 10, 10, sp, pt(0, 0, 0));
  const XRayViewGeometry view = makeView(pt(4.5, 4.5, 4.5), 0, 0, 16, 0.5);

  {
    auto f = FilterType::New(); // no input
    f->SetView(view);
    EXPECT_THROW(f->Update(), itk::ExceptionObject);
  }
  {
    auto f = FilterType::New(); // no view
    f->SetInput(ct);
    EXPECT_THROW(f->Update(), itk::ExceptionObject);
  }
  {
    auto empty = CTImageType::New();
    empty->SetRegions(CTImageType::SizeType{ { 0, 10, 10 } });
    empty->Allocate();
    auto f = FilterType::New();
    f->SetInput(empty);
    f->SetView(view);
    EXPECT_THROW(f->Update(), itk::ExceptionObject);
  }
  {
    auto nanCT = makeCT(10, 10, 10, sp, pt(0, 0, 0));
    nanCT->SetPixel({ { 3, 4, 5 } }, std::numeric_limits<float>::quiet_NaN());
    auto f = FilterType::New();
    f->SetInput(nanCT);
    f->SetView(view);
    try
    {
      f->Update();
      ADD_FAILURE() << "NaN not detected";
    }
    catch (const itk::ExceptionObject & e)
    {
      EXPECT_NE(std::string(e.GetDescription()).find("[3, 4, 5]"), std::string::npos) << e.GetDescription();
    }
  }
  {
    auto f = FilterType::New();
    auto bspline = itk::BSplineTransform<double, 3, 3>::New();
    EXPECT_THROW(f->SetTransform(bspline), itk::ExceptionObject);
    EXPECT_THROW(f->SetStepLength(0.0), itk::ExceptionObject);
    EXPECT_THROW(f->SetStepLength(-0.5), itk::ExceptionObject);
    EXPECT_THROW(f->SetMuWater(0.0), itk::ExceptionObject);
    EXPECT_THROW(f->SetThreshold(std::nan("")), itk::ExceptionObject);
  }
  {
    // A view that looks away from the CT: warning by default, error on request.
    auto f = FilterType::New();
    f->SetInput(ct);
    f->SetView(makeView(pt(500, 500, 500), 0, 0, 8, 0.5));
    itk::Object::GlobalWarningDisplayOff();
    EXPECT_NO_THROW(f->Update());
    itk::Object::GlobalWarningDisplayOn();
    EXPECT_EQ(f->GetNumberOfIntersectingRays(), 0u);
    f->ErrorOnNoIntersectionOn();
    EXPECT_THROW(f->Update(), itk::ExceptionObject);
  }
}
