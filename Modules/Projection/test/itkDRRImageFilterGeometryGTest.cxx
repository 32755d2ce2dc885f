/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
// DRRImageFilter against exact line integrals: sphere and box chords, oblique
// directions, rigid transforms, and Siddon against trilinear marching.
#include "itkDRRTestHelpers.h"
#include "itkSpineRegDRR.h"

#include "itkAffineTransform.h"
#include "itkEuler3DTransform.h"

using namespace drr_test;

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
