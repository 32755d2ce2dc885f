/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkXRayViewGeometry.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <limits>

using itk::XRayViewGeometry;
using PointType = XRayViewGeometry::PointType;
using VectorType = XRayViewGeometry::VectorType;

namespace
{
XRayViewGeometry
obliqueView()
{
  XRayViewGeometry::CArmParameters p;
  p.SourceToIsocenterDistance = 700;
  p.SourceToDetectorDistance = 1100;
  p.GantryAngleDegrees = 37;
  p.CranioCaudalAngleDegrees = -12;
  p.Isocenter[0] = 5;
  p.Isocenter[1] = -3;
  p.Isocenter[2] = 40;
  p.DetectorSize = { { 300, 200 } };
  p.DetectorSpacing[0] = 0.8;
  p.DetectorSpacing[1] = 0.6;
  p.PrincipalPointOffset = { { 4.0, -2.5 } };
  return XRayViewGeometry::FromCArm(p);
}

VectorType
vec(double x, double y, double z)
{
  VectorType v;
  v[0] = x;
  v[1] = y;
  v[2] = z;
  return v;
}

PointType
pt(double x, double y, double z)
{
  PointType v;
  v[0] = x;
  v[1] = y;
  v[2] = z;
  return v;
}
} // namespace

TEST(XRayViewGeometry, IsocenterLandsAtPrincipalPoint)
{
  XRayViewGeometry::CArmParameters p;
  p.DetectorSize = { { 101, 81 } };
  const auto view = XRayViewGeometry::FromCArm(p);
  double     i = -1, j = -1, lambda = 0;
  ASSERT_TRUE(view.Project(p.Isocenter, i, j, &lambda));
  EXPECT_NEAR(i, 50.0, 1e-9);
  EXPECT_NEAR(j, 40.0, 1e-9);
  EXPECT_NEAR(lambda, p.SourceToIsocenterDistance / p.SourceToDetectorDistance, 1e-12);
  const auto pp = view.GetPrincipalPoint();
  EXPECT_NEAR(pp[0], 50.0, 1e-9);
  EXPECT_NEAR(pp[1], 40.0, 1e-9);
  EXPECT_NEAR(view.GetSourceToDetectorDistance(), p.SourceToDetectorDistance, 1e-9);
  // AP: source anterior (-y), image u towards the patient's left, v inferior.
  EXPECT_NEAR(view.GetSource()[1], -p.SourceToIsocenterDistance, 1e-9);
  EXPECT_NEAR(view.GetDetectorU()[0], 1.0, 1e-12);
  EXPECT_NEAR(view.GetDetectorV()[2], -1.0, 1e-12);
  EXPECT_NEAR(view.GetDetectorNormal()[1], 1.0, 1e-12);

  // Lateral: the source on the patient's left.
  p.GantryAngleDegrees = 90;
  const auto lat = XRayViewGeometry::FromCArm(p);
  EXPECT_NEAR(lat.GetSource()[0], p.SourceToIsocenterDistance, 1e-9);

  // With an offset principal point, the isocentre lands at the offset point.
  p.GantryAngleDegrees = 0;
  p.PrincipalPointOffset = { { 5.0, -2.0 } };
  const auto off = XRayViewGeometry::FromCArm(p);
  ASSERT_TRUE(off.Project(p.Isocenter, i, j));
  EXPECT_NEAR(i, 50.0 + 5.0 / p.DetectorSpacing[0], 1e-9);
  EXPECT_NEAR(j, 40.0 - 2.0 / p.DetectorSpacing[1], 1e-9);
}

TEST(XRayViewGeometry, ProjectBackProjectRoundTrip)
{
  const auto view = obliqueView();
  for (double i : { 0.0, 17.3, 150.0, 299.0 })
  {
    for (double j : { 0.0, 99.5, 199.0 })
    {
      PointType  s;
      VectorType d;
      view.GetRay(i, j, s, d);
      for (double lambda : { 0.2, 0.55, 0.9, 1.0 })
      {
        const PointType x = s + d * lambda;
        double          pi, pj, pl;
        ASSERT_TRUE(view.Project(x, pi, pj, &pl));
        EXPECT_NEAR(pi, i, 1e-8);
        EXPECT_NEAR(pj, j, 1e-8);
        EXPECT_NEAR(pl, lambda, 1e-12);
      }
    }
  }
  // The detector point of pixel (i, j) is where the contract says.
  const PointType d = view.GetDetectorPoint(3, 4);
  const PointType e = view.GetDetectorOrigin() + view.GetDetectorU() * (3 * 0.8) + view.GetDetectorV() * (4 * 0.6);
  EXPECT_LT((d - e).GetNorm(), 1e-12);
  // A point behind the source does not project.
  double     i, j;
  const auto behind = view.GetSource() - view.GetDetectorNormal() * 10.0;
  EXPECT_FALSE(view.Project(behind, i, j));
}

TEST(XRayViewGeometry, ProjectionMatrixAgreesAndRebuildsTheView)
{
  const auto view = obliqueView();
  const auto P = view.GetProjectionMatrix();
  const auto x = pt(12, -30, 55);
  double     i, j;
  ASSERT_TRUE(view.Project(x, i, j));
  const double h0 = P(0, 0) * x[0] + P(0, 1) * x[1] + P(0, 2) * x[2] + P(0, 3);
  const double h1 = P(1, 0) * x[0] + P(1, 1) * x[1] + P(1, 2) * x[2] + P(1, 3);
  const double h2 = P(2, 0) * x[0] + P(2, 1) * x[1] + P(2, 2) * x[2] + P(2, 3);
  EXPECT_GT(h2, 0.0);
  EXPECT_NEAR(h0 / h2, i, 1e-9);
  EXPECT_NEAR(h1 / h2, j, 1e-9);

  // From the matrix (at an arbitrary positive scale) back to the same view.
  const auto back = XRayViewGeometry::FromProjectionMatrix(P * 3.7, view.GetSpacing(), view.GetSize());
  EXPECT_LT((back.GetSource() - view.GetSource()).GetNorm(), 1e-7);
  EXPECT_LT((back.GetDetectorOrigin() - view.GetDetectorOrigin()).GetNorm(), 1e-7);
  EXPECT_LT((back.GetDetectorU() - view.GetDetectorU()).GetNorm(), 1e-9);
  EXPECT_LT((back.GetDetectorV() - view.GetDetectorV()).GetNorm(), 1e-9);
  // A spacing the matrix does not imply is refused.
  auto wrong = view.GetSpacing();
  wrong[1] *= 1.5;
  EXPECT_THROW(XRayViewGeometry::FromProjectionMatrix(P, wrong, view.GetSize()), itk::ExceptionObject);
}

TEST(XRayViewGeometry, FromIntrinsicsPinhole)
{
  // A camera at the origin looking down +z: K with focal length f (pixels)
  // and principal point (cx, cy).
  const double                  f = 2000, cx = 255.5, cy = 127.5;
  XRayViewGeometry::Matrix3Type K, R;
  K.fill(0);
  K(0, 0) = f;
  K(1, 1) = f;
  K(0, 2) = cx;
  K(1, 2) = cy;
  K(2, 2) = 1;
  R.set_identity();
  itk::Vector<double, 3> t;
  t.Fill(0);
  XRayViewGeometry::SpacingType sp;
  sp.Fill(0.5);
  const auto view = XRayViewGeometry::FromIntrinsics(K, R, t, sp, { { 512, 256 } });
  EXPECT_NEAR(view.GetSourceToDetectorDistance(), f * 0.5, 1e-9);
  const auto pp = view.GetPrincipalPoint();
  EXPECT_NEAR(pp[0], cx, 1e-9);
  EXPECT_NEAR(pp[1], cy, 1e-9);
  double i, j;
  ASSERT_TRUE(view.Project(pt(10, 0, 1000), i, j));
  EXPECT_NEAR(i, cx + f * 10.0 / 1000.0, 1e-9);
}

TEST(XRayViewGeometry, JSONRoundTripAndContractKeys)
{
  const auto view = obliqueView();
  const auto dir = std::filesystem::temp_directory_path() / "spinereg_core_test";
  std::filesystem::create_directories(dir);
  const auto file = (dir / "view.json").string();
  view.WriteJSON(file);
  const auto back = XRayViewGeometry::ReadJSON(file);
  EXPECT_LT((back.GetSource() - view.GetSource()).GetNorm(), 1e-9);
  EXPECT_LT((back.GetDetectorOrigin() - view.GetDetectorOrigin()).GetNorm(), 1e-9);
  EXPECT_EQ(back.GetSize(), view.GetSize());
  EXPECT_EQ(back.GetIntensity(), XRayViewGeometry::IntensityType::LineIntegral);

  const std::string text = R"({"source": [0, -700, 0],
    "detector": {"origin": [-10, 400, 10], "u": [1, 0, 0], "v": [0, 0, -1],
                 "spacing": [0.5, 0.25], "size": [41, 81]},
    "intensity": "raw"})";
  const auto        v = XRayViewGeometry::FromJSONString(text);
  EXPECT_EQ(v.GetIntensity(), XRayViewGeometry::IntensityType::Raw);
  EXPECT_DOUBLE_EQ(v.GetSpacing()[1], 0.25);
  EXPECT_EQ(v.GetSize()[1], 81u);
  const auto ij = v.GetDetectorPoint(2, 4);
  EXPECT_DOUBLE_EQ(ij[0], -9.0);
  EXPECT_DOUBLE_EQ(ij[2], 9.0);

  EXPECT_THROW(XRayViewGeometry::FromJSONString("{not json"), itk::ExceptionObject);
  EXPECT_THROW(XRayViewGeometry::FromJSONString(R"({"source": [0,0,0]})"), itk::ExceptionObject);
  EXPECT_THROW(XRayViewGeometry::FromJSONString(R"({"source": [0,0], "detector": {}})"), itk::ExceptionObject);
  EXPECT_THROW(XRayViewGeometry::ReadJSON((dir / "missing.json").string()), itk::ExceptionObject);
  const std::string badIntensity = R"({"source": [0, -700, 0],
    "detector": {"origin": [-10, 400, 10], "u": [1, 0, 0], "v": [0, 0, -1],
                 "spacing": [0.5, 0.25], "size": [41, 81]}, "intensity": "log"})";
  EXPECT_THROW(XRayViewGeometry::FromJSONString(badIntensity), itk::ExceptionObject);
}

TEST(XRayViewGeometry, RejectsEachBadGeometry)
{
  const auto                    s = pt(0, -700, 0);
  const auto                    o = pt(-50, 400, 50);
  const auto                    u = vec(1, 0, 0);
  const auto                    v = vec(0, 0, -1);
  XRayViewGeometry::SpacingType sp;
  sp.Fill(0.5);
  const XRayViewGeometry::SizeType sz = { { 200, 200 } };
  EXPECT_NO_THROW(XRayViewGeometry(s, o, u, v, sp, sz));
  // Non-unit u or v.
  EXPECT_THROW(XRayViewGeometry(s, o, vec(2, 0, 0), v, sp, sz), itk::ExceptionObject);
  EXPECT_THROW(XRayViewGeometry(s, o, u, vec(0, 0, -0.9), sp, sz), itk::ExceptionObject);
  // Parallel u and v.
  EXPECT_THROW(XRayViewGeometry(s, o, u, vec(-1, 0, 0), sp, sz), itk::ExceptionObject);
  // Source on the detector plane.
  EXPECT_THROW(XRayViewGeometry(pt(0, 400, 0), o, u, v, sp, sz), itk::ExceptionObject);
  // Zero or negative spacing, zero size.
  auto zero = sp;
  zero[0] = 0;
  EXPECT_THROW(XRayViewGeometry(s, o, u, v, zero, sz), itk::ExceptionObject);
  zero[0] = -0.5;
  EXPECT_THROW(XRayViewGeometry(s, o, u, v, zero, sz), itk::ExceptionObject);
  EXPECT_THROW(XRayViewGeometry(s, o, u, v, sp, { { 0, 200 } }), itk::ExceptionObject);
  // NaN anywhere.
  const double nan = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(XRayViewGeometry(pt(nan, 0, 0), o, u, v, sp, sz), itk::ExceptionObject);
  EXPECT_THROW(XRayViewGeometry(s, pt(0, nan, 0), u, v, sp, sz), itk::ExceptionObject);
  EXPECT_THROW(XRayViewGeometry(s, o, vec(nan, 0, 0), v, sp, sz), itk::ExceptionObject);
  auto nsp = sp;
  nsp[1] = nan;
  EXPECT_THROW(XRayViewGeometry(s, o, u, v, nsp, sz), itk::ExceptionObject);
  // C-arm builder: detector between source and isocentre.
  XRayViewGeometry::CArmParameters p;
  p.SourceToDetectorDistance = 500;
  EXPECT_THROW(XRayViewGeometry::FromCArm(p), itk::ExceptionObject);
  // Image/view mismatch.
  const XRayViewGeometry view(s, o, u, v, sp, sz);
  auto                   img = view.AllocateImage();
  EXPECT_NO_THROW(view.CheckImageMatches(img, "X-ray"));
  const XRayViewGeometry other(s, o, u, v, sp, { { 100, 200 } });
  EXPECT_THROW(other.CheckImageMatches(img, "X-ray"), itk::ExceptionObject);
}
