/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkHUToAttenuationImageFilter.h"
#include "itkSpineRegTypes.h"

#include <gtest/gtest.h>

using CTImageType = itk::spinereg::CTImageType;

TEST(HUToAttenuation, Functor)
{
  itk::Functor::HUToAttenuation<float, float> f;
  EXPECT_FLOAT_EQ(f(-1000.0f), 0.0f);
  EXPECT_FLOAT_EQ(f(0.0f), 0.02f);
  EXPECT_FLOAT_EQ(f(1000.0f), 0.04f);
  EXPECT_FLOAT_EQ(f(-500.0f), 0.01f);
  EXPECT_FLOAT_EQ(f(-3024.0f), 0.0f) << "clamped at 0 below air";
  f.m_MuWater = 0.019;
  EXPECT_FLOAT_EQ(f(2000.0f), 0.057f);
  f.m_UseWindow = true;
  f.m_WindowMinimum = -200.0;
  f.m_WindowMaximum = 1000.0;
  EXPECT_FLOAT_EQ(f(-1000.0f), static_cast<float>(0.019 * 0.8)) << "cropped to the window first";
  EXPECT_FLOAT_EQ(f(3000.0f), static_cast<float>(0.019 * 2.0));
  EXPECT_FLOAT_EQ(f(100.0f), static_cast<float>(0.019 * 1.1));
  itk::Functor::HUToAttenuation<float, float> g;
  EXPECT_TRUE(f != g);
}

TEST(HUToAttenuation, FilterKeepsGeometryAndValidates)
{
  auto ct = CTImageType::New();
  ct->SetRegions(CTImageType::SizeType{ { 4, 3, 2 } });
  CTImageType::SpacingType sp;
  sp[0] = 0.7;
  sp[1] = 0.8;
  sp[2] = 1.5;
  ct->SetSpacing(sp);
  CTImageType::PointType o;
  o[0] = -3;
  o[1] = 2;
  o[2] = 9;
  ct->SetOrigin(o);
  CTImageType::DirectionType d;
  d.Fill(0.0);
  d(0, 1) = 1;
  d(1, 0) = -1;
  d(2, 2) = 1;
  ct->SetDirection(d);
  ct->Allocate();
  for (size_t k = 0; k < 24; ++k)
  {
    ct->GetBufferPointer()[k] = -1200.0f + 150.0f * k;
  }
  auto f = itk::HUToAttenuationImageFilter<CTImageType>::New();
  f->SetInput(ct);
  EXPECT_DOUBLE_EQ(f->GetMuWater(), 0.02);
  EXPECT_THROW(f->SetMuWater(-1.0), itk::ExceptionObject);
  EXPECT_THROW(f->SetWindow(10.0, -10.0), itk::ExceptionObject);
  f->Update();
  const CTImageType * out = f->GetOutput();
  EXPECT_EQ(out->GetDirection(), d);
  EXPECT_EQ(out->GetOrigin(), o);
  EXPECT_EQ(out->GetSpacing(), sp);
  for (size_t k = 0; k < 24; ++k)
  {
    const double hu = -1200.0 + 150.0 * k;
    EXPECT_NEAR(out->GetBufferPointer()[k], std::max(0.0, 0.02 * (1.0 + hu / 1000.0)), 1e-7);
  }
  f->SetWindow(-100.0, 500.0);
  EXPECT_TRUE(f->GetUseWindow());
  f->Update();
  EXPECT_NEAR(out->GetBufferPointer()[0], 0.02 * 0.9, 1e-7);
  EXPECT_NEAR(out->GetBufferPointer()[23], 0.02 * 1.5, 1e-7);
  f->RemoveWindow();
  f->Update();
  EXPECT_NEAR(out->GetBufferPointer()[23], 0.02 * (1.0 + (-1200.0 + 150.0 * 23) / 1000.0), 1e-7);
}
