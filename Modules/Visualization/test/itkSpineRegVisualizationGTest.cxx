/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkSpineRegRigidPose.h"
#include "itkSpineRegSurfaceRendering.h"
#include "itkSpineRegVertebraSurface.h"

#include "itkImageRegionIteratorWithIndex.h"

#include "gtest/gtest.h"

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iostream>

using namespace itk::spinereg;

namespace
{
/** A ball of `label` with radius r (mm) centred at physical point c, on a
 * grid with anisotropic spacing and an oblique direction. */
LabelImageType::Pointer
makeBall(const itk::Point<double, 3> & c, double r, int label)
{
  auto                      image = LabelImageType::New();
  LabelImageType::SizeType  size = { { 64, 60, 52 } };
  LabelImageType::IndexType start = { { 3, -2, 5 } };
  image->SetRegions(LabelImageType::RegionType(start, size));
  LabelImageType::SpacingType spacing;
  spacing[0] = 0.9;
  spacing[1] = 1.0;
  spacing[2] = 1.25;
  image->SetSpacing(spacing);
  // Rotation of 30 degrees about z then 20 about x.
  const double                  a = 30.0 * itk::Math::pi / 180.0, b = 20.0 * itk::Math::pi / 180.0;
  LabelImageType::DirectionType rz, rx;
  rz.SetIdentity();
  rx.SetIdentity();
  rz(0, 0) = std::cos(a);
  rz(0, 1) = -std::sin(a);
  rz(1, 0) = std::sin(a);
  rz(1, 1) = std::cos(a);
  rx(1, 1) = std::cos(b);
  rx(1, 2) = -std::sin(b);
  rx(2, 1) = std::sin(b);
  rx(2, 2) = std::cos(b);
  image->SetDirection(rx * rz);
  // Origin so that the grid's centre lands at c.
  image->SetOrigin(itk::Point<double, 3>());
  itk::ContinuousIndex<double, 3> mid;
  for (unsigned d = 0; d < 3; ++d)
  {
    mid[d] = start[d] + 0.5 * (size[d] - 1);
  }
  itk::Point<double, 3> p;
  image->TransformContinuousIndexToPhysicalPoint(mid, p);
  itk::Point<double, 3> origin;
  for (unsigned d = 0; d < 3; ++d)
  {
    origin[d] = c[d] - p[d];
  }
  image->SetOrigin(origin);
  image->Allocate(true);
  itk::ImageRegionIteratorWithIndex<LabelImageType> it(image, image->GetBufferedRegion());
  for (; !it.IsAtEnd(); ++it)
  {
    image->TransformIndexToPhysicalPoint(it.GetIndex(), p);
    if (p.EuclideanDistanceTo(c) <= r)
    {
      it.Set(static_cast<LabelPixelType>(label));
    }
  }
  return image;
}

itk::Point<double, 3>
point(double x, double y, double z)
{
  itk::Point<double, 3> p;
  p[0] = x;
  p[1] = y;
  p[2] = z;
  return p;
}
} // namespace

TEST(VertebraSurface, SphereAreaAndVolume)
{
  const double r = 20.0;
  const auto   c = point(12.0, -40.0, 95.0);
  auto         labels = makeBall(c, r, 22);
  const auto   mesh = ExtractLabelSurface(labels, 22);
  EXPECT_EQ(mesh.Label, 22);
  ASSERT_GT(mesh.Triangles.size(), 500u);
  const double area = ComputeSurfaceArea(mesh), volume = ComputeEnclosedVolume(mesh);
  const double trueArea = 4.0 * itk::Math::pi * r * r, trueVolume = 4.0 / 3.0 * itk::Math::pi * r * r * r;
  std::cout << "sphere r = 20 mm: " << mesh.Triangles.size() << " triangles, area / 4 pi r^2 = " << area / trueArea
            << ", volume / (4/3) pi r^3 = " << volume / trueVolume << std::endl;
  EXPECT_NEAR(area / trueArea, 1.0, 0.04) << "area " << area << " mm^2";
  EXPECT_NEAR(volume / trueVolume, 1.0, 0.04) << "volume " << volume << " mm^3";
  // In physical space (direction and spacing honoured): centred on c, every
  // vertex about r from it.
  EXPECT_LT(ComputeVertexCentroid(mesh).EuclideanDistanceTo(c), 0.3);
  for (const auto & p : mesh.Points)
  {
    ASSERT_NEAR(p.EuclideanDistanceTo(c), r, 1.2);
  }
  // Decimation halves the triangles (about).
  SurfaceExtractionOptions full;
  full.DecimationTargetReduction = 0.0;
  const auto dense = ExtractLabelSurface(labels, 22, full);
  EXPECT_GT(dense.Triangles.size(), 1.6 * mesh.Triangles.size());
}

TEST(VertebraSurface, WorldSpacePlacement)
{
  const double r = 15.0;
  const auto   c = point(0.0, 10.0, -30.0);
  auto         labels = makeBall(c, r, 20);
  const auto   ctMesh = ExtractLabelSurface(labels, 20);
  // A registration result maps world to CT: p_ct = T(p_world).
  auto       T = MakeRigidTransform(point(5, 5, 5), 0.2, -0.1, 0.3, 12.0, -7.0, 4.0);
  const auto world = SurfaceToWorld(ctMesh, T);
  ASSERT_EQ(world.Points.size(), ctMesh.Points.size());
  // Mapping each world vertex through T gives back the CT vertex...
  for (size_t k = 0; k < world.Points.size(); ++k)
  {
    ASSERT_LT(T->TransformPoint(world.Points[k]).EuclideanDistanceTo(ctMesh.Points[k]), 1e-9);
  }
  // ... so the world surface sits around T^-1(c), not T(c).
  const auto expected = InvertRigid(T)->TransformPoint(c);
  EXPECT_LT(ComputeVertexCentroid(world).EuclideanDistanceTo(expected), 0.3);
  EXPECT_GT(ComputeVertexCentroid(world).EuclideanDistanceTo(T->TransformPoint(c)), 10.0);
  EXPECT_NEAR(ComputeEnclosedVolume(world), ComputeEnclosedVolume(ctMesh), 1e-6 * ComputeEnclosedVolume(ctMesh));
}

TEST(VertebraSurface, WritesVtpAndStl)
{
  auto       labels = makeBall(point(0, 0, 0), 10.0, 21);
  const auto mesh = ExtractLabelSurface(labels, 21);
  for (const std::string name : { "spinereg_vis_test_surface.vtp", "spinereg_vis_test_surface.stl" })
  {
    std::remove(name.c_str());
    WriteSurface(mesh, name);
    std::ifstream in(name, std::ios::binary | std::ios::ate);
    ASSERT_TRUE(in.good()) << name;
    EXPECT_GT(static_cast<long>(in.tellg()), 1000) << name;
    std::remove(name.c_str());
  }
  // Binary STL: 80-byte header, count, 50 bytes per triangle.
  WriteSurface(mesh, "spinereg_vis_test_count.stl");
  std::ifstream in("spinereg_vis_test_count.stl", std::ios::binary | std::ios::ate);
  EXPECT_EQ(static_cast<size_t>(in.tellg()), 84 + 50 * mesh.Triangles.size());
  std::remove("spinereg_vis_test_count.stl");
  EXPECT_THROW(WriteSurface(mesh, "surface.obj"), itk::ExceptionObject);
  EXPECT_THROW(WriteSurface(SurfaceMesh(), "empty.vtp"), itk::ExceptionObject);
}

TEST(VertebraSurface, BadInput)
{
  auto labels = makeBall(point(0, 0, 0), 10.0, 21);
  EXPECT_THROW(ExtractLabelSurface(labels, 23), itk::ExceptionObject); // absent label
  EXPECT_THROW(ExtractLabelSurface(nullptr, 21), itk::ExceptionObject);
  SurfaceExtractionOptions bad;
  bad.DecimationTargetReduction = 1.0;
  EXPECT_THROW(ExtractLabelSurface(labels, 21, bad), itk::ExceptionObject);
  EXPECT_THROW(TransformSurface(SurfaceMesh(), nullptr), itk::ExceptionObject);
  const auto all = ExtractVertebraSurfaces(labels);
  ASSERT_EQ(all.size(), 1u);
  EXPECT_EQ(all[0].Label, 21);
}

TEST(SurfaceRendering, OffScreenRenderIsNotBlank)
{
  std::string why;
  if (!OffScreenRenderingAvailable(&why))
  {
    // CI runs this under xvfb-run and sets SPINEREG_REQUIRE_RENDERING=1.
    const char * require = std::getenv("SPINEREG_REQUIRE_RENDERING");
    ASSERT_FALSE(require && std::string(require) == "1") << why;
    GTEST_SKIP() << why;
  }
  // An X-ray view looking along +y at a ball on its central ray: the ball
  // must appear at the image centre and leave the corners white.
  itk::XRayViewGeometry::CArmParameters carm;
  carm.SourceToIsocenterDistance = 750.0;
  carm.SourceToDetectorDistance = 1200.0;
  carm.GantryAngleDegrees = 0.0;
  carm.DetectorSize = { { 200, 200 } };
  carm.DetectorSpacing.Fill(1.0);
  carm.Isocenter = point(0, 0, 0);
  const auto view = itk::XRayViewGeometry::FromCArm(carm);
  auto       labels = makeBall(point(0, 0, 0), 20.0, 22);
  const auto mesh = ExtractLabelSurface(labels, 22);
  const auto camera = CameraFromXRayView(view);
  EXPECT_THROW(RenderScene({}, {}, camera, 64, 64), itk::ExceptionObject);
  RenderedSurface s;
  s.Mesh = &mesh;
  const auto image = RenderScene({ s }, {}, camera, 160, 120);
  ASSERT_EQ(image->GetBufferedRegion().GetSize()[0], 160u);
  ASSERT_EQ(image->GetBufferedRegion().GetSize()[1], 120u);
  const auto * p = image->GetBufferPointer();
  auto         isWhite = [&](unsigned x, unsigned y) {
    const auto & q = p[y * 160 + x];
    return q[0] > 250 && q[1] > 250 && q[2] > 250;
  };
  size_t coloured = 0;
  for (unsigned y = 0; y < 120; ++y)
  {
    for (unsigned x = 0; x < 160; ++x)
    {
      coloured += !isWhite(x, y);
    }
  }
  EXPECT_FALSE(isWhite(80, 60));
  EXPECT_TRUE(isWhite(2, 2));
  EXPECT_TRUE(isWhite(157, 117));
  // The ball (radius 20 mm at 750 mm from the source) is magnified 1.6x onto
  // the 200 mm detector seen as 120 rows: a disc of radius ~19 pixels,
  // ~1150 pixels.
  EXPECT_GT(coloured, 300u);
  EXPECT_LT(coloured, 160u * 120u / 2);
}
