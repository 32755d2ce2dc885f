/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkSpineRegPhantomCase.h"

#include "itkSpineRegCaseTruth.h"
#include "itkSpineRegIO.h"
#include "itkSpineRegLabelUtilities.h"
#include "itkSpineRegRigidPose.h"
#include "itkXRayViewGeometry.h"

#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <filesystem>
#include <random>
#include <fstream>
#include <limits>
#include <set>

using namespace itk::spinereg;

namespace
{
std::string
TempDir(const std::string & name)
{
  auto dir = std::filesystem::temp_directory_path() / "spinereg_phantom_test" / name;
  std::filesystem::remove_all(dir);
  return dir.string();
}

PhantomCaseOptions
SmallOptions()
{
  PhantomCaseOptions o;
  o.Preset = "small";
  o.Seed = 5;
  return o;
}
} // namespace

TEST(PhantomCase, WritesACompleteReadableCase)
{
  const std::string  dir = TempDir("case");
  PhantomCaseOptions o = SmallOptions();
  o.PerturbMM = 3.0;
  o.PerturbDegrees = 2.0;
  std::vector<std::string> stages;
  double                   last = -1.0;
  o.Progress = [&](const std::string & stage, double f) {
    stages.push_back(stage);
    EXPECT_GE(f, last);
    last = f;
  };
  WritePhantomCase(dir, o);
  EXPECT_EQ(last, 1.0);
  EXPECT_GE(stages.size(), 5u);

  auto ct = ReadImage<CTImageType>(dir + "/ct.nii.gz", "CT");
  auto labels = ReadImage<LabelImageType>(dir + "/labels.nii.gz", "labels");
  CheckLabelMapMatches(ct, labels);
  const auto info = ComputeLabelInfo(labels);
  ASSERT_EQ(info.size(), 5u);
  EXPECT_EQ(info.front().Label, 20);
  EXPECT_EQ(info.back().Label, 24);

  const auto truth = ReadCaseTruth(dir + "/truth.json");
  ASSERT_TRUE(truth.Global);
  ASSERT_EQ(truth.Vertebrae.size(), 5u);
  EXPECT_NE(truth.InfoJSON.find("\"seed\":5"), std::string::npos) << truth.InfoJSON;
  for (const auto & l : info)
  {
    // Each vertebra's pose is the global one moved by at most the perturbation.
    const auto e = ComputeRigidPoseError(truth.Vertebrae.at(l.Label), truth.Global, l.Centroid);
    EXPECT_LT(e.RotationDegrees, 2.0 * std::sqrt(3.0) + 1e-6);
    EXPECT_LT(e.TranslationMM, 3.0 * std::sqrt(3.0) + 2.0 * std::sqrt(3.0) * M_PI / 180.0 * 30.0);
    EXPECT_GT(e.TranslationMM + e.RotationDegrees, 0.0);
  }
  const auto g =
    ComputeRigidPoseError(truth.Global, MakeRigidTransform(info[2].Centroid, 0, 0, 0, 0, 0, 0), info[2].Centroid);
  EXPECT_LT(g.RotationDegrees, 3.0 * std::sqrt(3.0) + 1e-6);

  for (const std::string v : { "ap", "lat" })
  {
    const auto view = itk::XRayViewGeometry::ReadJSON(dir + "/view_" + v + ".json");
    auto       xray = ReadImage<ProjectionImageType>(dir + "/xray_" + v + ".mha", "X-ray");
    view.CheckImageMatches(xray, "X-ray");
    CheckImageIsUsable(xray.GetPointer(), "X-ray");
    EXPECT_EQ(view.GetSize()[0], 96u);
    // The spine's centre (in the world) projects to the detector centre.
    auto       inv = InvertRigid(truth.Global);
    const auto centreWorld = inv->TransformPoint(info[2].Centroid);
    double     i, j;
    ASSERT_TRUE(view.Project(centreWorld, i, j));
    EXPECT_NEAR(i, 47.5, 8.0);
    EXPECT_NEAR(j, 47.5, 8.0);
    // Line integrals through a torso: positive, a few units, bone brighter.
    double       sum = 0.0, maxv = -1e9;
    const auto * b = xray->GetBufferPointer();
    const auto   n = xray->GetBufferedRegion().GetNumberOfPixels();
    for (size_t k = 0; k < n; ++k)
    {
      sum += b[k];
      maxv = std::max(maxv, static_cast<double>(b[k]));
    }
    EXPECT_GT(sum / n, 1.0) << v;
    EXPECT_LT(sum / n, 9.0) << v;
    EXPECT_GT(maxv, sum / n + 0.3) << v;
  }
  // No temporary files are left behind.
  for (const auto & entry : std::filesystem::directory_iterator(dir))
  {
    EXPECT_NE(entry.path().filename().string()[0], '.') << entry.path();
  }
}

TEST(PhantomCase, CroppedCTKeepsThePhysicalFrameAndTheXRaysSeeMore)
{
  // The same case with the CT cropped to the spine (+-15 mm across it): the
  // X-rays are the same images (they see the whole body), the CT is smaller,
  // and every labelled voxel keeps its physical position, so the truth holds.
  const std::string  full = TempDir("uncropped"), cropped = TempDir("cropped");
  PhantomCaseOptions o = SmallOptions();
  WritePhantomCase(full, o);
  o.CTCropMarginMM = 15.0;
  WritePhantomCase(cropped, o);
  auto ctFull = ReadImage<CTImageType>(full + "/ct.nii.gz", "CT");
  auto ctCrop = ReadImage<CTImageType>(cropped + "/ct.nii.gz", "CT");
  auto labFull = ReadImage<LabelImageType>(full + "/labels.nii.gz", "labels");
  auto labCrop = ReadImage<LabelImageType>(cropped + "/labels.nii.gz", "labels");
  CheckLabelMapMatches(ctCrop, labCrop);
  EXPECT_LT(ctCrop->GetBufferedRegion().GetNumberOfPixels(), 0.8 * ctFull->GetBufferedRegion().GetNumberOfPixels());
  const auto a = ComputeLabelInfo(labFull), b = ComputeLabelInfo(labCrop);
  ASSERT_EQ(a.size(), b.size());
  for (size_t k = 0; k < a.size(); ++k)
  {
    EXPECT_EQ(a[k].NumberOfVoxels, b[k].NumberOfVoxels);
    EXPECT_LT(a[k].Centroid.EuclideanDistanceTo(b[k].Centroid), 1e-6);
  }
  // A voxel keeps its HU at its physical point.
  const auto             c = b[2].Centroid;
  CTImageType::IndexType i, j;
  ASSERT_TRUE(ctFull->TransformPhysicalPointToIndex(c, i));
  ASSERT_TRUE(ctCrop->TransformPhysicalPointToIndex(c, j));
  EXPECT_EQ(ctFull->GetPixel(i), ctCrop->GetPixel(j));
  for (const std::string v : { "ap", "lat" })
  {
    auto       x0 = ReadImage<ProjectionImageType>(full + "/xray_" + v + ".mha", "X-ray");
    auto       x1 = ReadImage<ProjectionImageType>(cropped + "/xray_" + v + ".mha", "X-ray");
    const auto n = x0->GetBufferedRegion().GetNumberOfPixels();
    EXPECT_TRUE(std::equal(x0->GetBufferPointer(), x0->GetBufferPointer() + n, x1->GetBufferPointer())) << v;
  }
  o.CTCropMarginMM = -1.0;
  EXPECT_THROW(WritePhantomCase(cropped + "_bad", o), itk::ExceptionObject);
}

TEST(PhantomCase, RejectsBadOptionsAndLeavesNoPartialFiles)
{
  const std::string dir = TempDir("bad");
  auto              o = SmallOptions();
  o.Levels = "L4-L2";
  EXPECT_THROW(WritePhantomCase(dir, o), itk::ExceptionObject);
  o = SmallOptions();
  o.Preset = "huge";
  EXPECT_THROW(WritePhantomCase(dir, o), itk::ExceptionObject);
  o = SmallOptions();
  o.PerturbMM = -1.0;
  EXPECT_THROW(WritePhantomCase(dir, o), itk::ExceptionObject);
  // Acquisition settings are refused before anything is made (no empty folder).
  for (double PhantomCaseOptions::*field : { &PhantomCaseOptions::PhotonsPerPixel,
                                             &PhantomCaseOptions::ScatterToPrimaryRatio,
                                             &PhantomCaseOptions::NoiseSigmaHU,
                                             &PhantomCaseOptions::DetectorBlurSigmaMM,
                                             &PhantomCaseOptions::TubeVoltageKVp })
  {
    o = SmallOptions();
    o.*field = field == &PhantomCaseOptions::TubeVoltageKVp ? 0.0 : -1.0;
    EXPECT_THROW(WritePhantomCase(dir, o), itk::ExceptionObject);
  }
  EXPECT_FALSE(std::filesystem::exists(dir));
  // The output "directory" is a regular file: nothing can be written.
  std::filesystem::create_directories(std::filesystem::path(dir).parent_path());
  {
    std::ofstream f(dir);
    f << "x";
  }
  o = SmallOptions();
  o.Levels = "L3";
  EXPECT_THROW(WritePhantomCase(dir, o), itk::ExceptionObject);
  EXPECT_TRUE(std::filesystem::is_regular_file(dir));
  std::filesystem::remove(dir);
}

TEST(PhantomCase, CurvatureChangeTurnsAboutTheJointsAndKeepsTheMiddle)
{
  using namespace itk::spinereg;
  // Five centres along z (superior first), not on one line.
  std::vector<RigidTransformType::InputPointType> c(5);
  for (unsigned k = 0; k < 5; ++k)
  {
    c[k][0] = 0.3 * k;
    c[k][1] = -2.0 + 1.5 * std::sin(0.7 * k);
    c[k][2] = 120.0 - 30.0 * k;
  }
  std::mt19937                       rng(7);
  std::vector<std::array<double, 3>> angles;
  const auto                         m = MakeCurvatureChange(c, 20.0, 2.0, rng, &angles);
  ASSERT_EQ(m.size(), 5u);
  ASSERT_EQ(angles.size(), 4u);
  // The middle vertebra stays.
  for (unsigned d = 0; d < 3; ++d)
  {
    EXPECT_NEAR(m[2]->TransformPoint(c[2])[d], c[2][d], 1e-9);
    EXPECT_NEAR(m[2]->TransformPoint(c[0])[d], c[0][d], 1e-9);
  }
  double flexion = 0.0;
  for (unsigned k = 1; k < 5; ++k)
  {
    // Neighbours stay joined at their joint: both map the joint to the same point.
    RigidTransformType::InputPointType joint;
    for (unsigned d = 0; d < 3; ++d)
    {
      joint[d] = 0.5 * (c[k - 1][d] + c[k][d]);
    }
    const auto a = m[k - 1]->TransformPoint(joint), b = m[k]->TransformPoint(joint);
    EXPECT_LT(a.EuclideanDistanceTo(b), 1e-9) << "joint " << k;
    // Each joint's flexion within +-25 % of its share, bending and twist within the jitter.
    const double share = 20.0 / 4 * M_PI / 180.0;
    EXPECT_GE(angles[k - 1][0], 0.75 * share - 1e-12);
    EXPECT_LE(angles[k - 1][0], 1.25 * share + 1e-12);
    EXPECT_LE(std::abs(angles[k - 1][1]), 2.0 * M_PI / 180.0 + 1e-12);
    EXPECT_LE(std::abs(angles[k - 1][2]), 2.0 * M_PI / 180.0 + 1e-12);
    flexion += angles[k - 1][0];
  }
  EXPECT_NEAR(flexion, 20.0 * M_PI / 180.0, 0.25 * 20.0 * M_PI / 180.0);
  // The same seed gives the same motions; the ends really move.
  std::mt19937 again(7);
  const auto   m2 = MakeCurvatureChange(c, 20.0, 2.0, again);
  EXPECT_EQ(m2[4]->GetParameters(), m[4]->GetParameters());
  EXPECT_GT(m[0]->TransformPoint(c[0]).EuclideanDistanceTo(c[0]), 3.0);
  EXPECT_THROW(MakeCurvatureChange(c, std::nan(""), 2.0, rng), itk::ExceptionObject);
  EXPECT_THROW(MakeCurvatureChange(c, 20.0, -1.0, rng), itk::ExceptionObject);
}

TEST(PhantomCase, CurveChangeBendsTheTruthAndRecordsIt)
{
  using namespace itk::spinereg;
  const std::string  dir = ::testing::TempDir() + "/spinereg_curve_case";
  PhantomCaseOptions o;
  o.Preset = "small";
  o.Levels = "L2-L4";
  o.CurveChangeDegrees = 15.0;
  WritePhantomCase(dir, o);
  const auto truth = ReadCaseTruthDirectory(dir);
  ASSERT_EQ(truth.Vertebrae.size(), 3u);
  // The middle vertebra keeps the global pose; the others turn by several degrees relative to it.
  const auto                         mid = truth.Vertebrae.at(22), top = truth.Vertebrae.at(21);
  RigidTransformType::InputPointType p;
  for (const double x : { -30.0, 0.0, 40.0 })
  {
    p[0] = x;
    p[1] = 0.5 * x;
    p[2] = 10.0 - x;
    EXPECT_LT(mid->TransformPoint(p).EuclideanDistanceTo(truth.Global->TransformPoint(p)), 1e-6);
  }
  const auto relative = ComposeRigid(top, InvertRigid(mid));
  EXPECT_GT(std::abs(relative->GetAngleX()), 4.0 * M_PI / 180.0);
  EXPECT_NE(truth.InfoJSON.find("curvature_change_joints"), std::string::npos);
  o.CurveChangeDegrees = 90.0;
  EXPECT_THROW(WritePhantomCase(dir + "_bad", o), itk::ExceptionObject);
}

namespace
{
// A CT of air at 2 mm holding two bone cubes, labelled L2 (21) and L3 (22),
// 8 voxels a side, 52 mm apart along z; the label map on its grid.
void
MakeCubeCT(CTImageType::Pointer & ct, LabelImageType::Pointer & labels)
{
  CTImageType::SizeType size = { { 40, 40, 48 } };
  ct = CTImageType::New();
  ct->SetRegions(CTImageType::RegionType(size));
  CTImageType::SpacingType sp;
  sp.Fill(2.0);
  ct->SetSpacing(sp);
  CTImageType::PointType origin;
  origin[0] = -39.0;
  origin[1] = -41.0;
  origin[2] = -47.0;
  ct->SetOrigin(origin);
  ct->Allocate();
  ct->FillBuffer(-1000.0f);
  labels = LabelImageType::New();
  labels->CopyInformation(ct);
  labels->SetRegions(ct->GetBufferedRegion());
  labels->Allocate();
  labels->FillBuffer(0);
  for (int k = 0; k < 48; ++k)
  {
    for (int j = 16; j < 24; ++j)
    {
      for (int i = 16; i < 24; ++i)
      {
        const int label = k >= 2 && k < 10 ? 21 : (k >= 28 && k < 36 ? 22 : 0);
        if (label)
        {
          CTImageType::IndexType idx = { { i, j, k } };
          ct->SetPixel(idx, 1250.0f);
          labels->SetPixel(idx, static_cast<LabelPixelType>(label));
        }
      }
    }
  }
}

// The centroid of an X-ray's bright plateau near (i, j): the pixels within
// `radius` pixels of it above half their maximum (a bone cube's shadow, not
// the fainter soft tissue beside it).
void
Centroid(const ProjectionImageType * xray, double i, double j, double radius, double & ci, double & cj, double & mass)
{
  const auto   size = xray->GetBufferedRegion().GetSize();
  const auto * b = xray->GetBufferPointer();
  double       peak = 0.0;
  for (unsigned pass = 0; pass < 2; ++pass)
  {
    ci = cj = mass = 0.0;
    for (unsigned y = 0; y < size[1]; ++y)
    {
      for (unsigned x = 0; x < size[0]; ++x)
      {
        const double v = b[x + y * size[0]];
        if (std::hypot(x - i, y - j) > radius)
        {
          continue;
        }
        peak = pass == 0 ? std::max(peak, v) : peak;
        if (pass == 1 && v > 0.5 * peak)
        {
          ci += x;
          cj += y;
          mass += 1.0;
        }
      }
    }
  }
  if (mass > 0.0)
  {
    ci /= mass;
    cj /= mass;
  }
}
} // namespace

// Our X-ray simulator on a given CT: the vertebra of the levels moves with its
// own truth, the rest (here the L2 cube) with the global pose, the place the
// moved vertebra left holds soft tissue, and the CT written carries its noise.
TEST(CTCase, ImagesTheGivenCTAtTheTruthsPoses)
{
  CTImageType::Pointer    ct;
  LabelImageType::Pointer labels;
  MakeCubeCT(ct, labels);
  PhantomCaseOptions o;
  o.Preset = "small";
  o.Seed = 3;
  o.Levels = "L3";
  o.GlobalMM = 6.0;
  o.GlobalDegrees = 4.0;
  o.PerturbMM = 15.0;
  o.PerturbDegrees = 0.0;
  o.PhotonsPerPixel = 0.0;
  o.ScatterToPrimaryRatio = 0.0;
  o.DetectorBlurSigmaMM = 0.0;
  o.DetectorSize = 200;
  o.DetectorSpacingMM = 1.0;
  o.MaterialSpacingMM = 1.0;
  o.NoiseSigmaHU = 10.0;
  const std::string dir = TempDir("ctcase");
  WriteCTCase(dir, ct, labels, o);

  const auto truth = ReadCaseTruth(dir + "/truth.json");
  ASSERT_EQ(truth.Vertebrae.size(), 1u);
  const auto l3 = GetLabelInfo(labels, 22), l2 = GetLabelInfo(labels, 21);
  // L3's centroid is the spine's centre: the global pose turns about it.
  const auto toWorldGlobal = InvertRigid(truth.Global);
  const auto toWorldL3 = InvertRigid(truth.Vertebrae.at(22));
  const auto l3Moved = toWorldL3->TransformPoint(l3.Centroid);
  const auto l3Left = toWorldGlobal->TransformPoint(l3.Centroid);
  const auto l2World = toWorldGlobal->TransformPoint(l2.Centroid);
  unsigned   vacatedSeen = 0;
  for (const std::string v : { "ap", "lat" })
  {
    const auto view = itk::XRayViewGeometry::ReadJSON(dir + "/view_" + v + ".json");
    auto       xray = ReadImage<ProjectionImageType>(dir + "/xray_" + v + ".mha", "X-ray");
    double     mi, mj, li, lj, ti, tj;
    ASSERT_TRUE(view.Project(l3Moved, mi, mj));
    ASSERT_TRUE(view.Project(l3Left, li, lj));
    ASSERT_TRUE(view.Project(l2World, ti, tj));
    // The perturbation moved L3 by several pixels in this view (else the test
    // says nothing); each cube's shadow is about 26 pixels wide.
    ASSERT_GT(std::hypot(mi - li, mj - lj), 6.0) << v;
    double ci, cj, mass;
    Centroid(xray, mi, mj, 22.0, ci, cj, mass);
    EXPECT_GT(mass, 0.0) << v;
    EXPECT_NEAR(ci, mi, 0.8) << v;
    EXPECT_NEAR(cj, mj, 0.8) << v;
    Centroid(xray, ti, tj, 22.0, ci, cj, mass);
    EXPECT_NEAR(ci, ti, 0.8) << v;
    EXPECT_NEAR(cj, tj, 0.8) << v;
    // Where L3 was, outside its new shadow, only the soft tissue that fills
    // its place: more than nothing, well under the bone's line integral.
    const auto size = xray->GetBufferedRegion().GetSize();
    const auto at = [&](double i, double j) {
      return xray->GetBufferPointer()[std::lround(i) + std::lround(j) * size[0]];
    };
    if (std::max(std::abs(mi - li), std::abs(mj - lj)) > 16.0)
    {
      ++vacatedSeen;
      EXPECT_GT(at(li, lj), 0.1 * at(mi, mj)) << v;
      EXPECT_LT(at(li, lj), 0.6 * at(mi, mj)) << v;
    }
  }
  EXPECT_GT(vacatedSeen, 0u);
  // The CT written: the given one plus noise of 10 HU; the labels as given.
  auto written = ReadImage<CTImageType>(dir + "/ct.nii.gz", "CT");
  auto writtenLabels = ReadImage<LabelImageType>(dir + "/labels.nii.gz", "labels");
  ASSERT_EQ(written->GetBufferedRegion(), ct->GetBufferedRegion());
  double       s = 0.0, s2 = 0.0;
  const size_t n = ct->GetBufferedRegion().GetNumberOfPixels();
  for (size_t k = 0; k < n; ++k)
  {
    const double d = written->GetBufferPointer()[k] - ct->GetBufferPointer()[k];
    s += d;
    s2 += d * d;
    ASSERT_EQ(writtenLabels->GetBufferPointer()[k], labels->GetBufferPointer()[k]);
  }
  EXPECT_NEAR(s / n, 0.0, 0.2);
  EXPECT_NEAR(std::sqrt(s2 / n), 10.0, 0.2);

  // The same seed, the same case.
  const std::string again = TempDir("ctcase_again");
  WriteCTCase(again, ct, labels, o);
  auto         a = ReadImage<ProjectionImageType>(dir + "/xray_ap.mha", "X-ray");
  auto         b = ReadImage<ProjectionImageType>(again + "/xray_ap.mha", "X-ray");
  const size_t m = a->GetBufferedRegion().GetNumberOfPixels();
  EXPECT_TRUE(std::equal(a->GetBufferPointer(), a->GetBufferPointer() + m, b->GetBufferPointer()));
}

TEST(CTCase, RejectsBadInputAndLeavesNoFiles)
{
  CTImageType::Pointer    ct;
  LabelImageType::Pointer labels;
  MakeCubeCT(ct, labels);
  PhantomCaseOptions o;
  o.Preset = "small";
  o.Levels = "L2-L3";
  const std::string dir = TempDir("ctcase_bad");
  // Levels the label map does not hold.
  o.Levels = "L3-L4";
  EXPECT_THROW(WriteCTCase(dir, ct, labels, o), itk::ExceptionObject);
  o.Levels = "L2-L3";
  // A label map on another grid.
  auto shifted = LabelImageType::New();
  shifted->Graft(labels);
  auto origin = labels->GetOrigin();
  origin[0] += 1.0;
  shifted->SetOrigin(origin);
  EXPECT_THROW(WriteCTCase(dir, ct, shifted, o), itk::ExceptionObject);
  // NaN in the CT.
  CTImageType::IndexType idx = { { 3, 4, 5 } };
  ct->SetPixel(idx, std::numeric_limits<float>::quiet_NaN());
  EXPECT_THROW(WriteCTCase(dir, ct, labels, o), itk::ExceptionObject);
  EXPECT_THROW(WriteCTCase(dir, nullptr, labels, o), itk::ExceptionObject);
  if (std::filesystem::exists(dir))
  {
    EXPECT_TRUE(std::filesystem::is_empty(dir));
  }
}

TEST(CTCase, TotalSegmentatorVertebraeBecomeVerSe)
{
  auto                     labels = LabelImageType::New();
  LabelImageType::SizeType size = { { 8, 1, 1 } };
  labels->SetRegions(LabelImageType::RegionType(size));
  labels->Allocate();
  const int codes[8] = { 31, 27, 32, 43, 50, 26, 5, 0 };
  const int verse[8] = { 20, 24, 19, 8, 1, 26, 0, 0 };
  for (unsigned k = 0; k < 8; ++k)
  {
    labels->GetBufferPointer()[k] = static_cast<LabelPixelType>(codes[k]);
  }
  auto out = RelabelTotalSegmentatorVertebrae(labels);
  for (unsigned k = 0; k < 8; ++k)
  {
    EXPECT_EQ(out->GetBufferPointer()[k], verse[k]) << codes[k];
  }
  labels->FillBuffer(5);
  EXPECT_THROW(RelabelTotalSegmentatorVertebrae(labels), itk::ExceptionObject);
}
