/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
// Classic ITK test: basic object methods, set/get, exceptions, and one
// analytic value (a ray along a voxel row of a uniform slab).
#include "itkDRRImageFilter.h"
#include "itkSpineRegTypes.h"
#include "itkTestingMacros.h"
#include "itkEuler3DTransform.h"

#include <cmath>
#include <cstdlib>

int
itkDRRImageFilterTest(int, char *[])
{
  using CTImageType = itk::spinereg::CTImageType;
  using FilterType = itk::DRRImageFilter<CTImageType>;
  using MethodEnum = itk::DRRImageFilterEnums::Method;

  auto filter = FilterType::New();
  ITK_EXERCISE_BASIC_OBJECT_METHODS(filter, DRRImageFilter, ImageToImageFilter);

  // Defaults.
  ITK_TEST_EXPECT_EQUAL(filter->GetMethod(), MethodEnum::Siddon);
  ITK_TEST_EXPECT_EQUAL(filter->GetStepLength(), 0.0);
  ITK_TEST_EXPECT_EQUAL(filter->GetUseThreshold(), false);
  ITK_TEST_EXPECT_EQUAL(filter->GetMuWater(), 0.02);
  ITK_TEST_EXPECT_TRUE(filter->GetTransform() == nullptr);

  filter->SetMethod(MethodEnum::Trilinear);
  ITK_TEST_SET_GET_VALUE(MethodEnum::Trilinear, filter->GetMethod());
  filter->SetStepLength(0.25);
  ITK_TEST_SET_GET_VALUE(0.25, filter->GetStepLength());
  filter->SetMuWater(0.019);
  ITK_TEST_SET_GET_VALUE(0.019, filter->GetMuWater());
  filter->SetThreshold(-300.0);
  ITK_TEST_SET_GET_VALUE(-300.0, filter->GetThreshold());
  ITK_TEST_SET_GET_VALUE(true, filter->GetUseThreshold());
  filter->RemoveThreshold();
  ITK_TEST_SET_GET_VALUE(false, filter->GetUseThreshold());
  filter->SetBlockSize(4);
  ITK_TEST_SET_GET_VALUE(4u, filter->GetBlockSize());
  ITK_TEST_SET_GET_BOOLEAN(filter, ErrorOnNoIntersection, true);
  filter->ErrorOnNoIntersectionOff();

  ITK_TRY_EXPECT_EXCEPTION(filter->SetStepLength(0.0));
  ITK_TRY_EXPECT_EXCEPTION(filter->SetStepLength(-1.0));
  ITK_TRY_EXPECT_EXCEPTION(filter->SetMuWater(0.0));
  ITK_TRY_EXPECT_EXCEPTION(filter->Update()); // no input

  // A 20 x 10 x 10 CT of water (1 mm voxels) with the source on the x axis
  // through voxel row (y, z) = (5, 5): the central ray crosses 20 mm of water.
  auto ct = CTImageType::New();
  ct->SetRegions(CTImageType::SizeType{ { 20, 10, 10 } });
  ct->Allocate();
  ct->FillBuffer(0.0f);
  filter->SetInput(ct);
  ITK_TRY_EXPECT_EXCEPTION(filter->Update()); // no view

  itk::XRayViewGeometry::PointType  source, detector;
  itk::XRayViewGeometry::VectorType u, v;
  source[0] = -500.0;
  source[1] = 5.0;
  source[2] = 5.0;
  u.Fill(0.0);
  v.Fill(0.0);
  u[1] = 1.0;
  v[2] = 1.0;
  itk::XRayViewGeometry::SpacingType spacing;
  spacing.Fill(1.0);
  itk::XRayViewGeometry::SizeType size = { { 3, 3 } };
  detector[0] = 500.0;
  detector[1] = 4.0;
  detector[2] = 4.0; // pixel (1, 1) at (500, 5, 5)
  filter->SetView(itk::XRayViewGeometry(source, detector, u, v, spacing, size));
  filter->SetMuWater(0.02);
  for (MethodEnum method : { MethodEnum::Siddon, MethodEnum::Trilinear })
  {
    filter->SetMethod(method);
    ITK_TRY_EXPECT_NO_EXCEPTION(filter->Update());
    const double value = filter->GetOutput()->GetPixel({ { 1, 1 } });
    std::cout << method << ": central ray " << value << " (expected 0.4)" << std::endl;
    // Siddon is exact; trilinear, with the zero padding, conserves the
    // integral along a voxel row (the linear interpolant's integral).
    if (std::abs(value - 0.4) > 1e-5)
    {
      std::cerr << "Wrong line integral for " << method << ": " << value << std::endl;
      return EXIT_FAILURE;
    }
  }

  auto ct2 = CTImageType::New();
  ct2->SetRegions(CTImageType::SizeType{ { 4, 4, 4 } });
  ct2->Allocate();
  ct2->FillBuffer(std::nanf(""));
  filter->SetInput(ct2);
  ITK_TRY_EXPECT_EXCEPTION(filter->Update()); // NaN

  std::cout << "Test finished." << std::endl;
  return EXIT_SUCCESS;
}
