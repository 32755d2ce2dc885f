/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkSpineRegEvaluationCase.h"

#include "itkSpineRegRigidPose.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>

using namespace itk::spinereg;

namespace
{
using PointType = itk::Point<double, 3>;

PointType
point(double x, double y, double z)
{
  PointType p;
  p[0] = x;
  p[1] = y;
  p[2] = z;
  return p;
}

/** A case of two vertebrae given by their boxes (no images): label 3, a
 * 40 x 30 x 20 mm box about (0, 0, 100), and label 4 about (0, 0, 130); the
 * global truth is the identity, label 4 has a pose of its own. */
EvaluationCase
twoBoxCase()
{
  EvaluationCase c;
  c.Truth.Global = MakeRigidTransform(point(0, 0, 0), 0, 0, 0, 0, 0, 0);
  c.Truth.Vertebrae[4] = MakeRigidTransform(point(0, 0, 130), 0.0, 0.1, 0.0, 2.0, 0.0, 0.0);
  for (int label : { 3, 4 })
  {
    LabelInfo    info;
    const double z = label == 3 ? 100.0 : 130.0;
    info.Label = label;
    info.LowerIndex.Fill(0); // no label map: the box is given by its corners
    info.UpperIndex.Fill(0);
    info.Centroid = point(0, 0, z);
    info.Corners = BoxCorners(point(-20, -15, z - 10), point(20, 15, z + 10));
    c.Info.push_back(info);
  }
  return c;
}

LabelImageType::Pointer
blockLabels(int size, int label)
{
  // A size^3 block of `label` at index 1.. in a (size + 2)^3 map, spacing 2 mm.
  auto                     labels = LabelImageType::New();
  LabelImageType::SizeType s;
  s.Fill(static_cast<itk::SizeValueType>(size + 2));
  labels->SetRegions(s);
  LabelImageType::SpacingType sp;
  sp.Fill(2.0);
  labels->SetSpacing(sp);
  labels->Allocate();
  labels->FillBuffer(0);
  for (int z = 1; z <= size; ++z)
    for (int y = 1; y <= size; ++y)
      for (int x = 1; x <= size; ++x)
      {
        labels->SetPixel({ { x, y, z } }, static_cast<LabelImageType::PixelType>(label));
      }
  return labels;
}
} // namespace

TEST(EvaluationCase, BoxTREOfATranslationIsItsLength)
{
  const auto c = twoBoxCase();
  // 3 mm along x and 4 along z after the global truth: 5 mm at every corner.
  const auto shifted = MakeRigidTransform(point(0, 0, 0), 0, 0, 0, 3.0, 0.0, 4.0);
  const auto tre = VertebraTREs(c, shifted, { 3 });
  ASSERT_EQ(tre.size(), 1u);
  EXPECT_NEAR(tre[0], 5.0, 1e-9);
  EXPECT_NEAR(VertebraTREs(c, c.Truth.Global, { 3 }).at(0), 0.0, 1e-12);
}

TEST(EvaluationCase, BoxTREOfARotationMatchesTheAnalyticValue)
{
  const auto c = twoBoxCase();
  // A rotation by theta about the box's z axis moves each corner, at sqrt(20^2
  // + 15^2) = 25 mm from the axis, by the chord 2 * 25 * sin(theta / 2).
  const double theta = 0.1;
  const auto   rotated = MakeRigidTransform(point(0, 0, 100), 0, 0, theta, 0, 0, 0);
  EXPECT_NEAR(VertebraTREs(c, rotated, { 3 }).at(0), 50.0 * std::sin(theta / 2), 1e-9);
  // About x: the corners are sqrt(15^2 + 10^2) from the axis.
  const auto aboutX = MakeRigidTransform(point(0, 0, 100), theta, 0, 0, 0, 0, 0);
  EXPECT_NEAR(VertebraTREs(c, aboutX, { 3 }).at(0), 2.0 * std::sqrt(325.0) * std::sin(theta / 2), 1e-9);
}

TEST(EvaluationCase, EachVertebraIsScoredAgainstItsOwnTruth)
{
  const auto c = twoBoxCase();
  EXPECT_EQ(TruePose(c, 3), c.Truth.Global.GetPointer());
  EXPECT_EQ(TruePose(c, 4), c.Truth.Vertebrae.at(4).GetPointer());
  EXPECT_EQ(TruePose(c, 0), c.Truth.Global.GetPointer());
  // Every vertebra, in label order: the global pose is exact for 3 only.
  const auto atGlobal = VertebraTREs(c, c.Truth.Global, {});
  ASSERT_EQ(atGlobal.size(), 2u);
  EXPECT_NEAR(atGlobal[0], 0.0, 1e-12);
  EXPECT_GT(atGlobal[1], 1.0);
  EXPECT_NEAR(VertebraTREs(c, c.Truth.Vertebrae.at(4), { 4 }).at(0), 0.0, 1e-9);
  EXPECT_TRUE(VertebraTREs(c, c.Truth.Global, { 9 }).empty());
  // The offsets' centre: the mean of the chosen vertebrae's centroids.
  EXPECT_NEAR(RegionCentre(c, {})[2], 115.0, 1e-12);
  EXPECT_NEAR(RegionCentre(c, { 4 })[2], 130.0, 1e-12);
  EXPECT_THROW(RegionCentre(c, { 9 }), itk::ExceptionObject);
}

TEST(EvaluationCase, VoxelMTRE)
{
  const auto labels = blockLabels(3, 7);
  const auto pts = LabelVoxelPoints(labels, 7);
  ASSERT_EQ(pts.size(), 27u);
  EXPECT_DOUBLE_EQ(pts.front()[0], 2.0);                // index 1, spacing 2
  EXPECT_EQ(LabelVoxelPoints(labels, 7, 5).size(), 6u); // voxels 0, 5, ..., 25
  EXPECT_THROW(LabelVoxelPoints(labels, 8), itk::ExceptionObject);
  EXPECT_THROW(LabelVoxelPoints(nullptr, 7), itk::ExceptionObject);

  const auto truth = MakeRigidTransform(point(5, 5, 5), 0.1, 0.2, -0.1, 4.0, 1.0, -2.0);
  EXPECT_NEAR(MeanTargetRegistrationError(truth, truth, pts), 0.0, 1e-12);
  // Off the truth by a translation in CT space: its length at every voxel.
  auto shifted = MakeRigidTransform(point(5, 5, 5), 0.1, 0.2, -0.1, 4.0 + 3.0, 1.0, -2.0 + 4.0);
  EXPECT_NEAR(MeanTargetRegistrationError(shifted, truth, pts), 5.0, 1e-9);
  EXPECT_THROW(MeanTargetRegistrationError(truth, truth, {}), itk::ExceptionObject);
  EXPECT_THROW(MeanTargetRegistrationError(nullptr, truth, pts), itk::ExceptionObject);
}

TEST(EvaluationCase, VoxelSampleIsAtMostAbout20000)
{
  EvaluationCase c;
  c.Labels = blockLabels(30, 5); // 27000 voxels: every 2nd one
  EXPECT_EQ(VertebraVoxelSample(c, 5).size(), 13500u);
  c.Labels = blockLabels(20, 5); // 8000: all
  EXPECT_EQ(VertebraVoxelSample(c, 5).size(), 8000u);
}

TEST(EvaluationCase, CaseFilesAndTheirErrors)
{
  const auto dir = std::filesystem::temp_directory_path() / "spinereg_evaluation_case_test";
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  EXPECT_THROW(ReadCaseBeamDirection(dir.string()), itk::ExceptionObject);
  std::ofstream(dir / "us.json") << "{\"beam_direction\": [0, -1]}";
  EXPECT_THROW(ReadCaseBeamDirection(dir.string()), itk::ExceptionObject);
  std::ofstream(dir / "us.json") << "{\"beam_direction\": [0, -1, 0.5]}";
  const auto beam = ReadCaseBeamDirection(dir.string());
  EXPECT_EQ(beam[1], -1.0);
  EXPECT_EQ(beam[2], 0.5);
  // No CT in the directory: an ExceptionObject naming it.
  try
  {
    LoadEvaluationCase(dir.string());
    ADD_FAILURE() << "LoadEvaluationCase read a directory without a CT";
  }
  catch (const itk::ExceptionObject & e)
  {
    EXPECT_NE(std::string(e.GetDescription()).find("ct.nii.gz"), std::string::npos) << e.GetDescription();
  }
  std::filesystem::remove_all(dir);
}
