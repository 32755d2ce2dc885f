/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkDRRImageFilter.h"
#include "itkSpineRegDRR.h"
#include "itkSpineRegTypes.h"

#include "itkAffineTransform.h"
#include "itkBSplineTransform.h"
#include "itkCommand.h"
#include "itkEuler3DTransform.h"
#include "itkImageFileReader.h"
#include "itkImageFileWriter.h"
#include "itkImageRegionIteratorWithIndex.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <limits>
#include <set>
#include <unistd.h>

namespace
{
using CTImageType = itk::spinereg::CTImageType;
using ProjectionImageType = itk::spinereg::ProjectionImageType;
using FilterType = itk::DRRImageFilter<CTImageType>;
using MethodEnum = itk::DRRImageFilterEnums::Method;
using PointType = itk::Point<double, 3>;
using VectorType = itk::Vector<double, 3>;
using itk::XRayViewGeometry;

constexpr double muWater = 0.02;

PointType
pt(double x, double y, double z)
{
  PointType p;
  p[0] = x;
  p[1] = y;
  p[2] = z;
  return p;
}

/** A CT of air (-1000 HU). */
CTImageType::Pointer
makeCT(unsigned nx, unsigned ny, unsigned nz, const double spacing[3], const PointType & origin)
{
  auto                   ct = CTImageType::New();
  CTImageType::SizeType  size = { { nx, ny, nz } };
  CTImageType::IndexType start = { { 0, 0, 0 } };
  ct->SetRegions(CTImageType::RegionType(start, size));
  CTImageType::SpacingType sp;
  for (unsigned a = 0; a < 3; ++a)
  {
    sp[a] = spacing[a];
  }
  ct->SetSpacing(sp);
  ct->SetOrigin(origin);
  ct->Allocate();
  ct->FillBuffer(-1000.0f);
  return ct;
}

/** Rotation matrix from Euler angles (radians), R = Rz Ry Rx. */
CTImageType::DirectionType
rotation(double ax, double ay, double az)
{
  auto t = itk::Euler3DTransform<double>::New();
  t->SetRotation(ax, ay, az);
  CTImageType::DirectionType d;
  for (unsigned r = 0; r < 3; ++r)
  {
    for (unsigned c = 0; c < 3; ++c)
    {
      d(r, c) = t->GetMatrix()(r, c);
    }
  }
  return d;
}

/** A C-arm view centred on `iso` (small detector for fast tests). */
XRayViewGeometry
makeView(const PointType & iso, double gantryDeg, double cranioDeg, unsigned n, double pixel)
{
  XRayViewGeometry::CArmParameters p;
  p.SourceToIsocenterDistance = 500;
  p.SourceToDetectorDistance = 800;
  p.GantryAngleDegrees = gantryDeg;
  p.CranioCaudalAngleDegrees = cranioDeg;
  p.Isocenter = iso;
  p.DetectorSize = { { n, n } };
  p.DetectorSpacing[0] = pixel;
  p.DetectorSpacing[1] = pixel;
  return XRayViewGeometry::FromCArm(p);
}

ProjectionImageType::Pointer
render(const CTImageType *                  ct,
       const XRayViewGeometry &             view,
       MethodEnum                           method,
       const itk::Transform<double, 3, 3> * t = nullptr,
       double                               step = 0.0)
{
  auto f = FilterType::New();
  f->SetInput(ct);
  f->SetView(view);
  f->SetTransform(t);
  f->SetMethod(method);
  if (step > 0)
  {
    f->SetStepLength(step);
  }
  f->Update();
  ProjectionImageType::Pointer out = f->GetOutput();
  out->DisconnectPipeline();
  return out;
}

/** Length of the part of segment s + lambda w (lambda in [0,1]) inside the
 * axis-aligned box [lo, hi] (slab method). */
double
chordInBox(const double s[3], const double w[3], const double lo[3], const double hi[3])
{
  double t0 = 0.0, t1 = 1.0;
  for (unsigned a = 0; a < 3; ++a)
  {
    if (std::abs(w[a]) < 1e-300)
    {
      if (s[a] < lo[a] || s[a] > hi[a])
      {
        return 0.0;
      }
      continue;
    }
    double a0 = (lo[a] - s[a]) / w[a], a1 = (hi[a] - s[a]) / w[a];
    if (a0 > a1)
    {
      std::swap(a0, a1);
    }
    t0 = std::max(t0, a0);
    t1 = std::min(t1, a1);
  }
  const double len = std::sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2]);
  return t1 > t0 ? (t1 - t0) * len : 0.0;
}

/** Sets a box of voxels [i0, i1] (inclusive) to `hu`. */
void
fillBox(CTImageType * ct, const int i0[3], const int i1[3], float hu)
{
  for (int z = i0[2]; z <= i1[2]; ++z)
    for (int y = i0[1]; y <= i1[1]; ++y)
      for (int x = i0[0]; x <= i1[0]; ++x)
      {
        CTImageType::IndexType idx = { { x, y, z } };
        ct->SetPixel(idx, hu);
      }
}

/** Exact chord lengths through the voxel box [i0, i1] of `ct` (any
 * direction matrix) for the rays of `view`, the world mapped by `t`. */
void
expectBoxChords(const CTImageType *                  ct,
                const int                            i0[3],
                const int                            i1[3],
                double                               mu,
                const XRayViewGeometry &             view,
                const itk::Transform<double, 3, 3> * t,
                const ProjectionImageType *          drr,
                unsigned &                           hits)
{
  // The box in the CT's scaled index frame: local = D^T (p - origin), in mm.
  double lo[3], hi[3];
  for (unsigned a = 0; a < 3; ++a)
  {
    lo[a] = (i0[a] - 0.5) * ct->GetSpacing()[a];
    hi[a] = (i1[a] + 0.5) * ct->GetSpacing()[a];
  }
  const auto & D = ct->GetDirection();
  auto         toLocal = [&](const PointType & p, double out[3]) {
    const PointType q = t ? t->TransformPoint(p) : p;
    for (unsigned r = 0; r < 3; ++r)
    {
      out[r] = 0.0;
      for (unsigned c = 0; c < 3; ++c)
      {
        out[r] += D(c, r) * (q[c] - ct->GetOrigin()[c]);
      }
    }
  };
  hits = 0;
  double maxErr = 0.0;
  for (unsigned j = 0; j < view.GetSize()[1]; ++j)
  {
    for (unsigned i = 0; i < view.GetSize()[0]; ++i)
    {
      double s[3], d[3], w[3];
      toLocal(view.GetSource(), s);
      toLocal(view.GetDetectorPoint(i, j), d);
      for (unsigned a = 0; a < 3; ++a)
      {
        w[a] = d[a] - s[a];
      }
      const double                         expected = mu * chordInBox(s, w, lo, hi);
      const ProjectionImageType::IndexType idx = { { static_cast<long>(i), static_cast<long>(j) } };
      const double                         got = drr->GetPixel(idx);
      maxErr = std::max(maxErr, std::abs(got - expected));
      hits += expected > 0.0;
    }
  }
  // Float mu and float output: relative precision ~1e-6 of values ~1.
  EXPECT_LT(maxErr, 2e-5) << "max |DRR - exact chord * mu|";
}

double
maxAbs(const ProjectionImageType * a)
{
  double        m = 0.0;
  const float * p = a->GetBufferPointer();
  for (size_t k = 0; k < a->GetBufferedRegion().GetNumberOfPixels(); ++k)
  {
    m = std::max(m, std::abs(static_cast<double>(p[k])));
  }
  return m;
}

double
maxAbsDiff(const ProjectionImageType * a, const ProjectionImageType * b, double * mean = nullptr)
{
  double       m = 0.0, s = 0.0;
  const size_t n = a->GetBufferedRegion().GetNumberOfPixels();
  EXPECT_EQ(n, b->GetBufferedRegion().GetNumberOfPixels());
  for (size_t k = 0; k < n; ++k)
  {
    const double d = std::abs(static_cast<double>(a->GetBufferPointer()[k]) - b->GetBufferPointer()[k]);
    m = std::max(m, d);
    s += d;
  }
  if (mean)
  {
    *mean = s / n;
  }
  return m;
}

/** A homogeneous sphere (hu inside, air outside) with partial-volume voxels:
 * boundary voxels get the inside fraction of 6^3 sub-samples. */
CTImageType::Pointer
makeSphereCT(const PointType & centre, double radius, float hu, double h, unsigned n)
{
  const double sp[3] = { h, h, h };
  PointType    origin;
  for (unsigned a = 0; a < 3; ++a)
  {
    origin[a] = centre[a] - 0.5 * (n - 1) * h;
  }
  auto                                           ct = makeCT(n, n, n, sp, origin);
  itk::ImageRegionIteratorWithIndex<CTImageType> it(ct, ct->GetLargestPossibleRegion());
  const double                                   halfDiag = 0.5 * std::sqrt(3.0) * h;
  constexpr int                                  sub = 6;
  for (; !it.IsAtEnd(); ++it)
  {
    PointType p;
    ct->TransformIndexToPhysicalPoint(it.GetIndex(), p);
    const double r = p.EuclideanDistanceTo(centre);
    double       fraction;
    if (r < radius - halfDiag)
    {
      fraction = 1.0;
    }
    else if (r > radius + halfDiag)
    {
      fraction = 0.0;
    }
    else
    {
      int inside = 0;
      for (int a = 0; a < sub; ++a)
        for (int b = 0; b < sub; ++b)
          for (int c = 0; c < sub; ++c)
          {
            const double dx = p[0] - centre[0] + ((a + 0.5) / sub - 0.5) * h;
            const double dy = p[1] - centre[1] + ((b + 0.5) / sub - 0.5) * h;
            const double dz = p[2] - centre[2] + ((c + 0.5) / sub - 0.5) * h;
            inside += (dx * dx + dy * dy + dz * dz <= radius * radius);
          }
      fraction = static_cast<double>(inside) / (sub * sub * sub);
    }
    // mu is linear in HU, so a partial-volume HU gives a partial-volume mu.
    it.Set(static_cast<float>(-1000.0 + fraction * (hu + 1000.0)));
  }
  return ct;
}
} // namespace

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

namespace
{
/** Writes the CT as an uncompressed MetaImage in the temporary folder (the
 * name carries `tag` and the process id); returns the file name. */
std::string
writeTemporaryMetaImage(const CTImageType * ct, const std::string & tag)
{
  const std::string file =
    (std::filesystem::temp_directory_path() / ("spinereg_drr_" + tag + "_" + std::to_string(::getpid()) + ".mha"))
      .string();
  auto writer = itk::ImageFileWriter<CTImageType>::New();
  writer->SetInput(ct);
  writer->SetFileName(file);
  writer->Update();
  return file;
}
} // namespace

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

TEST(DRRImageFilter, HomogeneousSphereChordLengths)
{
  // Sphere of radius 12 mm, 1000 HU (mu = 0.04 /mm), on a 0.5 mm grid with
  // partial-volume boundary voxels. Expected: 2 sqrt(r^2 - d^2) mu, d the
  // distance of the ray from the centre.
  const PointType  centre = pt(10, -5, 30);
  const double     r = 12.0, h = 0.5, mu = 0.04;
  auto             ct = makeSphereCT(centre, r, 1000.0f, h, 56);
  XRayViewGeometry view = makeView(centre, 30, 10, 48, 0.9); // ~0.56 mm at the sphere
  for (MethodEnum method : { MethodEnum::Siddon, MethodEnum::Trilinear })
  {
    auto   drr = render(ct, view, method);
    double maxErrInner = 0.0, sumErr = 0.0, sumSigned = 0.0, maxErrAll = 0.0;
    int    count = 0;
    for (unsigned j = 0; j < 48; ++j)
    {
      for (unsigned i = 0; i < 48; ++i)
      {
        const PointType                      s = view.GetSource();
        const PointType                      d = view.GetDetectorPoint(i, j);
        const VectorType                     w = d - s;
        const VectorType                     c = centre - s;
        const double                         t = (c * w) / (w * w);
        const double                         dist = (c - w * t).GetNorm();
        const double                         expected = dist < r ? 2.0 * std::sqrt(r * r - dist * dist) * mu : 0.0;
        const ProjectionImageType::IndexType idx = { { static_cast<long>(i), static_cast<long>(j) } };
        const double                         err = std::abs(drr->GetPixel(idx) - expected);
        maxErrAll = std::max(maxErrAll, err);
        if (dist < r - 2 * h)
        {
          maxErrInner = std::max(maxErrInner, err);
          sumErr += err;
          sumSigned += drr->GetPixel(idx) - expected;
          ++count;
        }
      }
    }
    ASSERT_GT(count, 800) << "most of the detector should see the sphere";
    // Tolerances. The partial-volume voxelization is exact in volume, but a
    // ray through a boundary voxel sees the voxel's mean fraction rather than
    // its own chord inside the voxel; that error arises only at the two
    // boundary crossings, up to about half a voxel of path each (measured: max
    // 1.04 h mu Siddon, 0.55 h mu trilinear, mean 0.19 h mu, away from the rim). It is
    // nearly unbiased: the mean signed error is small (measured -0.04 to -0.06 h mu).
    // Within 2 voxels of grazing the chord is very sensitive to the
    // voxelization, so only a looser bound applies there.
    EXPECT_LT(maxErrInner, 1.3 * h * mu) << method;
    EXPECT_LT(sumErr / count, 0.25 * h * mu) << method;
    EXPECT_LT(std::abs(sumSigned / count), 0.1 * h * mu) << method;
    EXPECT_LT(maxErrAll, 3.0 * h * mu) << method;
    // A wrong length scale (e.g. index units instead of mm) would be off by 2x.
  }
}

TEST(DRRImageFilter, AxisAlignedBoxExactChordSiddon)
{
  const double sp[3] = { 0.8, 0.6, 1.1 };
  auto         ct = makeCT(40, 36, 30, sp, pt(-12.0, 7.0, 3.0));
  const int    i0[3] = { 10, 5, 8 }, i1[3] = { 29, 24, 21 };
  fillBox(ct, i0, i1, 500.0f); // mu = 0.03
  PointType centre;
  ct->TransformIndexToPhysicalPoint(CTImageType::IndexType{ { 20, 15, 15 } }, centre);
  for (double gantry : { 0.0, 90.0, 33.0 })
  {
    XRayViewGeometry view = makeView(centre, gantry, 17.0, 40, 1.0);
    auto             drr = render(ct, view, MethodEnum::Siddon);
    unsigned         hits = 0;
    expectBoxChords(ct, i0, i1, 0.03, view, nullptr, drr, hits);
    EXPECT_GT(hits, 300u);
  }
}

TEST(DRRImageFilter, RotatedBoxExactChordSiddon)
{
  // The same box in a CT with an oblique direction matrix (a rotated box in
  // world space), and then also seen through a rigid transform.
  const double sp[3] = { 0.8, 0.6, 1.1 };
  auto         ct = makeCT(40, 36, 30, sp, pt(-12.0, 7.0, 3.0));
  ct->SetDirection(rotation(0.3, -0.5, 0.8));
  const int i0[3] = { 10, 5, 8 }, i1[3] = { 29, 24, 21 };
  fillBox(ct, i0, i1, 500.0f);
  PointType centre;
  ct->TransformIndexToPhysicalPoint(CTImageType::IndexType{ { 20, 15, 15 } }, centre);
  XRayViewGeometry view = makeView(centre, 20.0, -8.0, 40, 1.0);
  unsigned         hits = 0;
  auto             drr = render(ct, view, MethodEnum::Siddon);
  expectBoxChords(ct, i0, i1, 0.03, view, nullptr, drr, hits);
  EXPECT_GT(hits, 300u);

  auto t = itk::Euler3DTransform<double>::New();
  t->SetCenter(centre);
  t->SetRotation(0.2, 0.1, -0.4);
  itk::Euler3DTransform<double>::OutputVectorType tr;
  tr[0] = 3.0;
  tr[1] = -2.0;
  tr[2] = 1.5;
  t->SetTranslation(tr);
  drr = render(ct, view, MethodEnum::Siddon, t);
  expectBoxChords(ct, i0, i1, 0.03, view, t, drr, hits);
  EXPECT_GT(hits, 300u);
}

TEST(DRRImageFilter, ObliqueDirectionEqualsAxisAlignedWithTransform)
{
  // CT_obl: p = o + R S c. CT_ax (identity direction, same buffer) seen
  // through T(p) = o + R^T (p - o) samples the same voxel at every world point.
  const double    sp[3] = { 0.9, 0.7, 1.2 };
  const PointType o = pt(-5, 4, 12);
  auto            obl = makeSphereCT(pt(0, 0, 0), 9.0, 800.0f, 0.8, 32);
  obl->SetSpacing(CTImageType::SpacingType(sp));
  obl->SetOrigin(o);
  // Add an asymmetric box so that a wrong rotation shows.
  const int i0[3] = { 2, 3, 20 }, i1[3] = { 8, 12, 28 };
  fillBox(obl, i0, i1, 1500.0f);
  const CTImageType::DirectionType R = rotation(0.4, 0.25, -0.6);
  obl->SetDirection(R);

  auto ax = makeCT(32, 32, 32, sp, o);
  std::copy(obl->GetBufferPointer(), obl->GetBufferPointer() + 32 * 32 * 32, ax->GetBufferPointer());

  auto t = itk::AffineTransform<double, 3>::New();
  t->SetCenter(o);
  itk::AffineTransform<double, 3>::MatrixType m;
  for (unsigned r = 0; r < 3; ++r)
    for (unsigned c = 0; c < 3; ++c)
      m(r, c) = R(c, r);
  t->SetMatrix(m);

  PointType centre;
  obl->TransformIndexToPhysicalPoint(CTImageType::IndexType{ { 16, 16, 16 } }, centre);
  XRayViewGeometry view = makeView(centre, 40.0, 5.0, 40, 1.0);
  for (MethodEnum method : { MethodEnum::Siddon, MethodEnum::Trilinear })
  {
    auto   a = render(obl, view, method);
    auto   b = render(ax, view, method, t);
    double mean = 0.0;
    EXPECT_GT(maxAbs(a), 0.3);
    EXPECT_LT(maxAbsDiff(a, b, &mean), 1e-4 * maxAbs(a)) << method;
    // And the direction matters: ignoring it (as ITK's ray caster does) differs.
    auto c = render(ax, view, method);
    EXPECT_GT(maxAbsDiff(a, c), 0.1 * maxAbs(a)) << method;
  }
}

TEST(DRRImageFilter, RigidTransformMovesProjectionOfAPoint)
{
  // A small dense cube at CT point q appears in the world at T^-1(q); its
  // DRR centroid must land where the view projects T^-1(q).
  const double sp[3] = { 0.5, 0.5, 0.5 };
  auto         ct = makeCT(60, 60, 60, sp, pt(-15, -15, -15));
  const int    i0[3] = { 38, 20, 25 }, i1[3] = { 40, 22, 27 };
  fillBox(ct, i0, i1, 3000.0f);
  PointType q;
  ct->TransformIndexToPhysicalPoint(CTImageType::IndexType{ { 39, 21, 26 } }, q);

  auto t = itk::Euler3DTransform<double>::New();
  t->SetCenter(pt(1, 2, 3));
  t->SetRotation(0.15, -0.2, 0.35);
  itk::Euler3DTransform<double>::OutputVectorType tr;
  tr[0] = 4.0;
  tr[1] = -3.0;
  tr[2] = 2.0;
  t->SetTranslation(tr);
  auto inverse = itk::Euler3DTransform<double>::New();
  ASSERT_TRUE(t->GetInverse(inverse));
  const PointType world = inverse->TransformPoint(q);

  XRayViewGeometry view = makeView(pt(0, 0, 0), 25.0, 10.0, 64, 0.8);
  double           ei = 0, ej = 0;
  ASSERT_TRUE(view.Project(world, ei, ej));
  for (MethodEnum method : { MethodEnum::Siddon, MethodEnum::Trilinear })
  {
    auto   drr = render(ct, view, method, t);
    double sw = 0, si = 0, sj = 0;
    for (unsigned j = 0; j < 64; ++j)
      for (unsigned i = 0; i < 64; ++i)
      {
        const double w = drr->GetPixel({ { static_cast<long>(i), static_cast<long>(j) } });
        sw += w;
        si += w * i;
        sj += w * j;
      }
    ASSERT_GT(sw, 0.0);
    // The cube's projection is ~3 px wide; its centroid agrees with the
    // projected centre to a small fraction of a pixel (perspective shifts it slightly).
    EXPECT_NEAR(si / sw, ei, 0.1) << method;
    EXPECT_NEAR(sj / sw, ej, 0.1) << method;
    // Without the transform the cube is elsewhere (several pixels away).
    auto   plain = render(ct, view, method);
    double pw = 0, pi = 0;
    for (unsigned j = 0; j < 64; ++j)
      for (unsigned i = 0; i < 64; ++i)
      {
        const double w = plain->GetPixel({ { static_cast<long>(i), static_cast<long>(j) } });
        pw += w;
        pi += w * i;
      }
    double pix, pjx;
    ASSERT_TRUE(view.Project(q, pix, pjx));
    EXPECT_NEAR(pi / pw, pix, 0.1);
    EXPECT_GT(std::abs(pix - ei) + std::abs(pjx - ej), 3.0);
  }
}

TEST(DRRImageFilter, SiddonAndTrilinearAgree)
{
  // A smooth-edged object: partial-volume sphere plus a soft-tissue body.
  const PointType  centre = pt(0, 0, 0);
  auto             ct = makeSphereCT(centre, 14.0, 1200.0f, 0.7, 48);
  XRayViewGeometry view = makeView(centre, 60, -15, 48, 0.8);
  auto             siddon = render(ct, view, MethodEnum::Siddon);
  auto             tri = render(ct, view, MethodEnum::Trilinear); // automatic step 0.35 mm
  auto             triFine = render(ct, view, MethodEnum::Trilinear, nullptr, 0.05);
  double           mean = 0.0;
  const double     range = maxAbs(siddon);
  ASSERT_GT(range, 1.0);
  // Trilinear interpolation blurs the boundary by up to one voxel, which
  // moves a near-tangent chord's value; the rest agrees closely.
  EXPECT_LT(maxAbsDiff(siddon, tri, &mean), 0.03 * range);
  EXPECT_LT(mean, 0.005 * range); // measured 0.3 %
  EXPECT_LT(maxAbsDiff(siddon, triFine, &mean), 0.03 * range);
  // The step matters little once it is below the voxel size.
  EXPECT_LT(maxAbsDiff(tri, triFine, &mean), 0.01 * range);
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

namespace
{
/** True when both images have the same size and the same bits in every pixel. */
bool
bitwiseEqual(const ProjectionImageType * a, const ProjectionImageType * b)
{
  const size_t n = a->GetBufferedRegion().GetNumberOfPixels();
  return a->GetBufferedRegion() == b->GetBufferedRegion() &&
         std::memcmp(a->GetBufferPointer(), b->GetBufferPointer(), n * sizeof(float)) == 0;
}

/** An off-centre sphere in air plus a denser box and a slab of soft tissue,
 * anisotropic spacing and an oblique direction: lots of air (empty blocks),
 * and rays that cross block faces, edges and corners. */
CTImageType::Pointer
makeSkippingCT()
{
  auto                     ct = makeSphereCT(pt(3, -2, 1), 9.0, 800.0f, 0.7, 44);
  CTImageType::SpacingType sp;
  sp[0] = 0.7;
  sp[1] = 0.9;
  sp[2] = 0.6;
  ct->SetSpacing(sp);
  ct->SetDirection(rotation(0.2, -0.1, 0.3));
  const int b0[3] = { 30, 5, 8 }, b1[3] = { 37, 12, 30 };
  fillBox(ct, b0, b1, 1500.0f);
  const int s0[3] = { 2, 30, 2 }, s1[3] = { 40, 33, 9 };
  fillBox(ct, s0, s1, 40.0f);
  return ct;
}
} // namespace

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
  EXPECT_THROW(itk::spinereg::RenderDRRs(static_cast<const CTImageType *>(nullptr), views, nullptr), itk::ExceptionObject);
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
