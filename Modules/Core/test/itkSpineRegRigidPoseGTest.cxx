/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkSpineRegIO.h"
#include "itkSpineRegLabelUtilities.h"
#include "itkSpineRegRigidPose.h"

#include "itkAffineTransform.h"
#include "itkVersorRigid3DTransform.h"

#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>

using namespace itk::spinereg;

namespace
{
std::string
tempPath(const std::string & name)
{
  auto dir = std::filesystem::temp_directory_path() / "spinereg_core_test";
  std::filesystem::create_directories(dir);
  return (dir / name).string();
}
} // namespace

TEST(RigidPose, ReadWriteRoundTripAndVersorConversion)
{
  RigidTransformType::InputPointType c;
  c[0] = 10;
  c[1] = -20;
  c[2] = 30;
  auto              t = MakeRigidTransform(c, 0.1, -0.2, 0.3, 1, 2, 3);
  const std::string f = tempPath("pose.tfm");
  WriteTransformAtomic(t, f);
  auto                               r = ReadRigidTransform(f);
  RigidTransformType::InputPointType p;
  p[0] = 5;
  p[1] = 7;
  p[2] = -9;
  EXPECT_LT((r->TransformPoint(p) - t->TransformPoint(p)).GetNorm(), 1e-9);
  EXPECT_LT((r->GetCenter() - c).GetNorm(), 1e-12);

  // A VersorRigid3D file is read as the same rigid map.
  auto v = itk::VersorRigid3DTransform<double>::New();
  v->SetCenter(c);
  v->SetMatrix(t->GetMatrix());
  v->SetTranslation(t->GetTranslation());
  WriteTransformAtomic(v, tempPath("versor.tfm"));
  auto rv = ReadRigidTransform(tempPath("versor.tfm"));
  EXPECT_LT((rv->TransformPoint(p) - t->TransformPoint(p)).GetNorm(), 1e-9);
}

TEST(RigidPose, RejectsNonRigidAndMissingFiles)
{
  auto a = itk::AffineTransform<double, 3>::New();
  a->Scale(1.1);
  WriteTransformAtomic(a, tempPath("scaled.tfm"));
  EXPECT_THROW(ReadRigidTransform(tempPath("scaled.tfm")), itk::ExceptionObject);
  EXPECT_THROW(ReadRigidTransform(tempPath("does-not-exist.tfm")), itk::ExceptionObject);
  // A reflection is orthogonal but not a rotation.
  auto m = itk::AffineTransform<double, 3>::New();
  auto M = m->GetMatrix();
  M(0, 0) = -1;
  m->SetMatrix(M);
  WriteTransformAtomic(m, tempPath("mirror.tfm"));
  EXPECT_THROW(ReadRigidTransform(tempPath("mirror.tfm")), itk::ExceptionObject);
}

TEST(RigidPose, ComposeInvertAndErrors)
{
  RigidTransformType::InputPointType c;
  c.Fill(4.0);
  auto                               a = MakeRigidTransform(c, 0.2, 0.0, 0.1, 3, 0, -1);
  auto                               b = MakeRigidTransform(c, -0.1, 0.3, 0.0, 0, 5, 2);
  auto                               ab = ComposeRigid(a, b);
  RigidTransformType::InputPointType p;
  p[0] = 1;
  p[1] = -2;
  p[2] = 8;
  EXPECT_LT((ab->TransformPoint(p) - a->TransformPoint(b->TransformPoint(p))).GetNorm(), 1e-9);
  auto ai = InvertRigid(a);
  EXPECT_LT((ai->TransformPoint(a->TransformPoint(p)) - p).GetNorm(), 1e-9);

  // A pure 10 degree rotation about the reference point: 0 mm, 10 degrees.
  auto       id = MakeRigidTransform(c, 0, 0, 0, 0, 0, 0);
  auto       r10 = MakeRigidTransform(c, 0, 10.0 * M_PI / 180.0, 0, 0, 0, 0);
  const auto e = ComputeRigidPoseError(r10, id, c);
  EXPECT_NEAR(e.TranslationMM, 0.0, 1e-9);
  EXPECT_NEAR(e.RotationDegrees, 10.0, 1e-9);
  // TRE of a pure 2 mm shift is 2 mm at every target.
  auto                  s = MakeRigidTransform(c, 0, 0, 0, 0, 2, 0);
  itk::Point<double, 3> lo, hi;
  lo.Fill(-10);
  hi.Fill(10);
  EXPECT_NEAR(ComputeTargetRegistrationError(s, id, BoxCorners(lo, hi)), 2.0, 1e-12);
  EXPECT_THROW(ComputeTargetRegistrationError(s, id, PointListType{}), itk::ExceptionObject);
}

TEST(LabelUtilities, InfoCentroidBoxAndMismatch)
{
  auto                       labels = LabelImageType::New();
  LabelImageType::RegionType region;
  LabelImageType::SizeType   size = { { 20, 10, 8 } };
  region.SetSize(size);
  labels->SetRegions(region);
  LabelImageType::SpacingType sp;
  sp[0] = 0.5;
  sp[1] = 1.0;
  sp[2] = 2.0;
  labels->SetSpacing(sp);
  labels->Allocate(true);
  // Label 21 fills x in [2,5], y in [1,2], z = 3.
  for (int x = 2; x <= 5; ++x)
    for (int y = 1; y <= 2; ++y)
      labels->SetPixel({ { x, y, 3 } }, 21);
  labels->SetPixel({ { 10, 5, 5 } }, 22);
  const auto info = ComputeLabelInfo(labels);
  ASSERT_EQ(info.size(), 2u);
  EXPECT_EQ(info[0].Label, 21);
  EXPECT_EQ(info[0].NumberOfVoxels, 8u);
  EXPECT_NEAR(info[0].Centroid[0], 3.5 * 0.5, 1e-12);
  EXPECT_NEAR(info[0].Centroid[1], 1.5, 1e-12);
  EXPECT_NEAR(info[0].Centroid[2], 6.0, 1e-12);
  EXPECT_NEAR(info[0].Corners[7][0], 5.5 * 0.5, 1e-12);
  EXPECT_NEAR(info[0].Corners[0][2], 2.5 * 2.0, 1e-12);
  EXPECT_EQ(VertebraName(21), "L2");
  EXPECT_EQ(VertebraLabelFromName("L2"), 21);
  EXPECT_EQ(VertebraLabelFromName("X9"), -1);
  EXPECT_THROW(GetLabelInfo(labels, 23), itk::ExceptionObject);

  auto ct = CTImageType::New();
  ct->SetRegions(region);
  ct->SetSpacing(sp);
  ct->Allocate(true);
  EXPECT_NO_THROW(CheckLabelMapMatches(ct, labels));
  sp[2] = 2.5;
  ct->SetSpacing(sp);
  EXPECT_THROW(CheckLabelMapMatches(ct, labels), itk::ExceptionObject);
}

TEST(SpineRegIO, AtomicWriteLeavesNoPartialFile)
{
  auto                    img = CTImageType::New();
  CTImageType::RegionType region;
  region.SetSize({ { 4, 4, 4 } });
  img->SetRegions(region);
  img->Allocate(true);
  const std::string bad = tempPath("no-such-dir/ct.nii.gz");
  EXPECT_THROW(WriteImageAtomic(img.GetPointer(), bad), itk::ExceptionObject);
  EXPECT_FALSE(std::filesystem::exists(bad));
  // A folder of its own: other tests write (atomically) into the shared one
  // at the same time when CTest runs in parallel.
  std::filesystem::create_directories(std::filesystem::path(tempPath("atomic")));
  const std::string good = tempPath("atomic/ct.nii.gz");
  WriteImageAtomic(img.GetPointer(), good);
  auto back = ReadImage<CTImageType>(good, "CT");
  EXPECT_EQ(back->GetLargestPossibleRegion().GetSize()[2], 4u);
  // No temporary files left behind.
  for (const auto & e : std::filesystem::directory_iterator(std::filesystem::path(good).parent_path()))
  {
    EXPECT_EQ(e.path().filename().string().find(".tmp"), std::string::npos) << e.path();
  }
  // A 3D image read as 2D is refused (it has 4 slices).
  EXPECT_THROW(ReadImage<ProjectionImageType>(good, "X-ray"), itk::ExceptionObject);
  // NaN is refused by the usability check.
  img->GetBufferPointer()[5] = std::nanf("");
  EXPECT_THROW(CheckImageIsUsable(img.GetPointer(), "CT"), itk::ExceptionObject);
}

#include "itkSpineRegCaseTruth.h"

TEST(CaseTruth, RoundTrip)
{
  CaseTruth                          truth;
  RigidTransformType::InputPointType c;
  c[0] = 1;
  c[1] = 2;
  c[2] = 3;
  truth.Global = MakeRigidTransform(c, 0.01, -0.02, 0.03, 1.5, -2.5, 0.5);
  truth.Vertebrae[20] = MakeRigidTransform(c, 0.05, 0.0, 0.0, 0.0, 1.0, 0.0);
  truth.InfoJSON = R"({"seed": 7})";
  const std::string f = tempPath("truth.json");
  WriteCaseTruth(f, truth);
  const auto                         back = ReadCaseTruth(f);
  RigidTransformType::InputPointType p;
  p.Fill(9.0);
  EXPECT_LT((back.Global->TransformPoint(p) - truth.Global->TransformPoint(p)).GetNorm(), 1e-9);
  ASSERT_EQ(back.Vertebrae.count(20), 1u);
  EXPECT_LT((back.Vertebrae.at(20)->TransformPoint(p) - truth.Vertebrae[20]->TransformPoint(p)).GetNorm(), 1e-9);
  EXPECT_NE(back.InfoJSON.find("seed"), std::string::npos);
  EXPECT_THROW(ReadCaseTruth(tempPath("nope.json")), itk::ExceptionObject);
}
