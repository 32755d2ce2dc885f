/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkRadiativeGaussianTestVertebra_h
#define itkRadiativeGaussianTestVertebra_h

// Test data built in code (until the Phantom module lands): a small CT of one
// vertebra-like bone (body with a cortical shell, arch, spinous and transverse
// processes, asymmetric on purpose) in soft tissue, and X-rays made by
// ray-casting that voxel CT with trilinear sampling: a different model from
// the Gaussian projector being tested.

#include "itkSpineRegTypes.h"
#include "itkXRayViewGeometry.h"

#include <cmath>

namespace radgstest
{
using itk::spinereg::CTImageType;
using itk::spinereg::LabelImageType;

struct TestCase
{
  CTImageType::Pointer    CT;
  LabelImageType::Pointer Labels;
};

inline TestCase
MakeVertebraCT(double spacing = 1.0)
{
  TestCase  t;
  const int n[3] = { static_cast<int>(110 / spacing), static_cast<int>(96 / spacing), static_cast<int>(90 / spacing) };
  CTImageType::SizeType  size = { { static_cast<itk::SizeValueType>(n[0]),
                                    static_cast<itk::SizeValueType>(n[1]),
                                    static_cast<itk::SizeValueType>(n[2]) } };
  CTImageType::PointType origin;
  origin[0] = -55 + 0.5 * spacing;
  origin[1] = -48 + 0.5 * spacing;
  origin[2] = 100 - 45 + 0.5 * spacing; // a CT frame that is not the world's
  CTImageType::SpacingType sp;
  sp.Fill(spacing);
  t.CT = CTImageType::New();
  t.CT->SetRegions(size);
  t.CT->SetOrigin(origin);
  t.CT->SetSpacing(sp);
  t.CT->Allocate();
  t.Labels = LabelImageType::New();
  t.Labels->SetRegions(size);
  t.Labels->SetOrigin(origin);
  t.Labels->SetSpacing(sp);
  t.Labels->Allocate();
  for (int z = 0; z < n[2]; ++z)
  {
    for (int y = 0; y < n[1]; ++y)
    {
      for (int x = 0; x < n[0]; ++x)
      {
        const itk::Index<3>    idx = { { x, y, z } };
        CTImageType::PointType p;
        t.CT->TransformIndexToPhysicalPoint(idx, p);
        const double X = p[0], Y = p[1], Z = p[2] - 100;
        // Soft tissue inside a body contour (elliptic cylinder), air outside.
        double hu = (std::pow(X / 52.0, 2) + std::pow(Y / 46.0, 2) < 1) ? 40 : -1000;
        bool   bone = false;
        // Body: elliptic cylinder centred at y = -8, radii 17 x 13, |Z| < 11.
        const double rb = std::pow(X / 17.0, 2) + std::pow((Y + 8) / 13.0, 2);
        if (rb < 1 && std::abs(Z) < 11)
        {
          bone = true;
          hu = (rb > 0.75 || std::abs(Z) > 9.5) ? 1100 : 250;
        }
        // Arch: ring behind the body (centre y = 12, radii 6..10), |Z| < 6.
        const double ra = std::hypot(X, Y - 12);
        if (ra > 6 && ra < 10 && Y > 6 && std::abs(Z) < 6)
        {
          bone = true;
          hu = 900;
        }
        // Spinous process: posterior, tilted down.
        if (std::abs(X) < 2.5 && Y > 19 && Y < 29 && std::abs(Z + 0.3 * (Y - 19)) < 4)
        {
          bone = true;
          hu = 900;
        }
        // Transverse processes, the left longer than the right (asymmetry).
        if (Y > 8 && Y < 13 && std::abs(Z - 1) < 3.5 && ((X > 8 && X < 30) || (X < -8 && X > -24)))
        {
          bone = true;
          hu = 800;
        }
        t.CT->SetPixel(idx, static_cast<float>(hu));
        t.Labels->SetPixel(idx, bone ? 22 : 0);
      }
    }
  }
  return t;
}

/** Line integrals of mu = 0.02 (1 + HU/1000) (clamped at 0) of the CT placed
 * in the world by the inverse of worldToCT, trilinear sampling every `step` mm. */
inline itk::spinereg::ProjectionImageType::Pointer
RayCast(const CTImageType *                       ct,
        const itk::XRayViewGeometry &             view,
        const itk::spinereg::RigidTransformType * worldToCT,
        double                                    step = 0.5)
{
  auto          image = view.AllocateImage();
  const auto    size = ct->GetLargestPossibleRegion().GetSize();
  const float * buf = ct->GetBufferPointer();
  auto          sample = [&](const itk::ContinuousIndex<double, 3> & c) {
    int    i0[3];
    double f[3];
    for (int d = 0; d < 3; ++d)
    {
      const double fl = std::floor(c[d]);
      i0[d] = static_cast<int>(fl);
      f[d] = c[d] - fl;
      if (i0[d] < 0 || i0[d] + 1 >= static_cast<int>(size[d]))
      {
        return 0.0;
      }
    }
    double v = 0;
    for (int k = 0; k < 8; ++k)
    {
      const int    dx = k & 1, dy = (k >> 1) & 1, dz = (k >> 2) & 1;
      const double w = (dx ? f[0] : 1 - f[0]) * (dy ? f[1] : 1 - f[1]) * (dz ? f[2] : 1 - f[2]);
      const double hu = buf[(i0[2] + dz) * size[0] * size[1] + (i0[1] + dy) * size[0] + i0[0] + dx];
      v += w * std::max(0.0, 0.02 * (1 + hu / 1000));
    }
    return v;
  };
  // March only near the CT: lambda range around the CT's centre.
  itk::Index<3>          mid = { { static_cast<itk::IndexValueType>(size[0] / 2),
                                   static_cast<itk::IndexValueType>(size[1] / 2),
                                   static_cast<itk::IndexValueType>(size[2] / 2) } };
  CTImageType::PointType cCT;
  ct->TransformIndexToPhysicalPoint(mid, cCT);
  const auto   inv = worldToCT->GetInverseTransform();
  const auto   cW = inv->TransformPoint(cCT);
  const double radius =
    0.5 * std::sqrt(double(size[0] * size[0] + size[1] * size[1] + size[2] * size[2])) * ct->GetSpacing()[0];
  for (unsigned j = 0; j < view.GetSize()[1]; ++j)
  {
    for (unsigned i = 0; i < view.GetSize()[0]; ++i)
    {
      itk::XRayViewGeometry::PointType  s;
      itk::XRayViewGeometry::VectorType d;
      view.GetRay(i, j, s, d);
      const double L = d.GetNorm();
      const double lc = ((cW - s) * d) / (L * L);
      double       sum = 0;
      for (double l = (lc * L - radius); l <= lc * L + radius; l += step)
      {
        const auto                      x = s + d * (l / L);
        const auto                      y = worldToCT->TransformPoint(x);
        itk::ContinuousIndex<double, 3> c;
        ct->TransformPhysicalPointToContinuousIndex(y, c);
        sum += sample(c) * step;
      }
      itk::Index<2> idx = { { i, j } };
      image->SetPixel(idx, static_cast<float>(sum));
    }
  }
  return image;
}

inline itk::XRayViewGeometry
TestView(double gantry, const itk::XRayViewGeometry::PointType & iso)
{
  itk::XRayViewGeometry::CArmParameters p;
  p.GantryAngleDegrees = gantry;
  p.Isocenter = iso;
  p.DetectorSize = { { 140, 110 } };
  p.DetectorSpacing.Fill(0.8);
  return itk::XRayViewGeometry::FromCArm(p);
}
} // namespace radgstest

#endif
