/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkDRRTestHelpers_h
#define itkDRRTestHelpers_h

// The synthetic CTs, C-arm views, renderings and image comparisons shared by
// the Projection module's DRR tests.
#include "itkDRRImageFilter.h"
#include "itkSpineRegTypes.h"

#include "itkEuler3DTransform.h"
#include "itkImageFileWriter.h"
#include "itkImageRegionIteratorWithIndex.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <string>
#include <unistd.h>

namespace drr_test
{
using CTImageType = itk::spinereg::CTImageType;
using ProjectionImageType = itk::spinereg::ProjectionImageType;
using FilterType = itk::DRRImageFilter<CTImageType>;
using MethodEnum = itk::DRRImageFilterEnums::Method;
using PointType = itk::Point<double, 3>;
using VectorType = itk::Vector<double, 3>;
using itk::XRayViewGeometry;

constexpr double muWater = 0.02;

inline PointType
pt(double x, double y, double z)
{
  PointType p;
  p[0] = x;
  p[1] = y;
  p[2] = z;
  return p;
}

/** A CT of air (-1000 HU). */
inline CTImageType::Pointer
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
inline CTImageType::DirectionType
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
inline XRayViewGeometry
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

inline ProjectionImageType::Pointer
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
inline double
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
inline void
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
inline void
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

inline double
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

inline double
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
inline CTImageType::Pointer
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

/** Writes the CT as an uncompressed MetaImage in the temporary folder (the
 * name carries `tag` and the process id); returns the file name. */
inline std::string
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

/** True when both images have the same size and the same bits in every pixel. */
inline bool
bitwiseEqual(const ProjectionImageType * a, const ProjectionImageType * b)
{
  const size_t n = a->GetBufferedRegion().GetNumberOfPixels();
  return a->GetBufferedRegion() == b->GetBufferedRegion() &&
         std::memcmp(a->GetBufferPointer(), b->GetBufferPointer(), n * sizeof(float)) == 0;
}

/** An off-centre sphere in air plus a denser box and a slab of soft tissue,
 * anisotropic spacing and an oblique direction: lots of air (empty blocks),
 * and rays that cross block faces, edges and corners. */
inline CTImageType::Pointer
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
} // namespace drr_test

#endif
