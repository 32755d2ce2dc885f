/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkVolumeGradientTestHelpers_h
#define itkVolumeGradientTestHelpers_h

// Test inputs built in code: small CTs with an oblique direction matrix and a
// non-zero origin, and an X-ray simulator that is deliberately NOT the
// registration model (fine 0.25 mm nearest-neighbour sampling, polychromatic
// beam hardening, Gaussian blur, quantum noise).

#include "itkEuler3DTransform.h"
#include "itkSpineRegTypes.h"
#include "itkXRayViewGeometry.h"

#include <cmath>
#include <functional>
#include <random>

namespace vgtest
{
using CT = itk::spinereg::CTImageType;
using Proj = itk::spinereg::ProjectionImageType;

/** An n^3 CT at `spacing` mm, rotated by (ax, ay, az) degrees, centred on
 * `centre`, filled with f(physical point). */
inline CT::Pointer
MakeCT(unsigned                                                     n,
       double                                                       spacing,
       const std::function<double(const itk::Point<double, 3> &)> & f,
       double                                                       ax = 10.0,
       double                                                       ay = -7.0,
       double                                                       az = 25.0,
       itk::Point<double, 3>                                        centre = itk::Point<double, 3>(0.0))
{
  auto         img = CT::New();
  CT::SizeType sz;
  sz.Fill(n);
  img->SetRegions(sz);
  CT::SpacingType sp;
  sp.Fill(spacing);
  img->SetSpacing(sp);
  auto rot = itk::Euler3DTransform<double>::New();
  rot->SetRotation(ax * M_PI / 180.0, ay * M_PI / 180.0, az * M_PI / 180.0);
  CT::DirectionType dir;
  for (unsigned r = 0; r < 3; ++r)
  {
    for (unsigned c = 0; c < 3; ++c)
    {
      dir(r, c) = rot->GetMatrix()(r, c);
    }
  }
  img->SetDirection(dir);
  // origin so that the volume centre sits at `centre`
  CT::PointType origin;
  for (unsigned r = 0; r < 3; ++r)
  {
    double o = centre[r];
    for (unsigned c = 0; c < 3; ++c)
    {
      o -= dir(r, c) * spacing * 0.5 * (n - 1.0);
    }
    origin[r] = o;
  }
  img->SetOrigin(origin);
  img->Allocate();
  itk::Index<3> idx;
  for (idx[2] = 0; idx[2] < static_cast<long>(n); ++idx[2])
  {
    for (idx[1] = 0; idx[1] < static_cast<long>(n); ++idx[1])
    {
      for (idx[0] = 0; idx[0] < static_cast<long>(n); ++idx[0])
      {
        itk::Point<double, 3> p;
        img->TransformIndexToPhysicalPoint(idx, p);
        img->SetPixel(idx, static_cast<float>(f(p)));
      }
    }
  }
  return img;
}

/** A vertebra-like object in HU (body with cortical shell, a posterior arch
 * and three processes) in a soft-tissue ellipsoid (30 x 30 x 20 mm semi-axes,
 * centred at y = 5) in air; it fits inside a 72 mm cube at any rotation. */
inline double
VertebraHU(const itk::Point<double, 3> & p)
{
  const double x = p[0], y = p[1], z = p[2];
  double       hu = -1000.0;
  if ((x / 30.0) * (x / 30.0) + ((y - 5.0) / 30.0) * ((y - 5.0) / 30.0) + (z / 20.0) * (z / 20.0) < 1.0)
  {
    hu = 40.0;
  }
  // body: elliptic cylinder, axis z, centred at y = -6
  const double rb = std::sqrt((x / 16.0) * (x / 16.0) + ((y + 6.0) / 12.0) * ((y + 6.0) / 12.0));
  if (rb < 1.0 && std::abs(z) < 11.0)
  {
    hu = (rb > 0.8 || std::abs(z) > 9.0) ? 900.0 : 250.0;
  }
  // arch (ring) behind the body
  const double ra = std::sqrt(x * x + (y - 14.0) * (y - 14.0));
  if (ra > 6.0 && ra < 9.0 && y > 8.0 && std::abs(z - 1.0) < 5.0)
  {
    hu = 800.0;
  }
  // spinous process (posterior, tilted down) and transverse processes
  if (std::abs(x) < 2.5 && y > 22.0 && y < 33.0 && std::abs(z + 0.3 * (y - 22.0)) < 3.5)
  {
    hu = 800.0;
  }
  if (std::abs(y - 13.0) < 2.5 && std::abs(x) > 8.0 && std::abs(x) < 26.0 && std::abs(z - 2.0 + 0.1 * x) < 3.0)
  {
    hu = 800.0;
  }
  return hu;
}

/** A C-arm view (gantry angle in degrees) with a small detector. */
inline itk::XRayViewGeometry
MakeView(double gantryDeg, double cranioDeg = 0.0, unsigned size = 128, double spacing = 1.0)
{
  itk::XRayViewGeometry::CArmParameters p;
  p.SourceToIsocenterDistance = 600.0;
  p.SourceToDetectorDistance = 1000.0;
  p.GantryAngleDegrees = gantryDeg;
  p.CranioCaudalAngleDegrees = cranioDeg;
  p.DetectorSize[0] = size;
  p.DetectorSize[1] = size;
  p.DetectorSpacing.Fill(spacing);
  return itk::XRayViewGeometry::FromCArm(p);
}

/** Simulated X-ray (line-integral domain) of `ct` seen through the
 * world-to-CT pose `worldToCT`: nearest-neighbour sampling at 0.25 mm of
 * mu = 0.02 (1 + HU/1000) (HU below -1000 clamped), a two-energy spectrum
 * (beam hardening), 0.6 px Gaussian blur and quantum noise at I0 photons. */
inline Proj::Pointer
SimulateXRay(const CT *                            ct,
             const itk::XRayViewGeometry &         view,
             const itk::Euler3DTransform<double> * worldToCT,
             unsigned                              seed = 1,
             double                                photons = 2e4)
{
  auto                img = view.AllocateImage();
  const auto          nu = view.GetSize()[0], nv = view.GetSize()[1];
  std::vector<double> p(nu * nv, 0.0);
  for (unsigned j = 0; j < nv; ++j)
  {
    for (unsigned i = 0; i < nu; ++i)
    {
      itk::XRayViewGeometry::PointType  s;
      itk::XRayViewGeometry::VectorType d;
      view.GetRay(i, j, s, d);
      const double L = d.GetNorm();
      const double step = 0.25;
      double       acc = 0.0;
      // Only the part of the ray near the isocentre can meet the CT.
      for (double t = 500.0; t < 700.0; t += step)
      {
        itk::Point<double, 3> w = s + d * (t / L);
        auto                  c = worldToCT->TransformPoint(w);
        itk::Index<3>         idx;
        if (ct->TransformPhysicalPointToIndex(c, idx))
        {
          const double hu = std::max(-1000.0, static_cast<double>(ct->GetPixel(idx)));
          acc += 0.02 * (1.0 + hu / 1000.0) * step;
        }
      }
      p[j * nu + i] = acc;
    }
  }
  std::mt19937                     rng(seed);
  std::normal_distribution<double> gauss(0.0, 1.0);
  float *                          out = img->GetBufferPointer();
  for (unsigned j = 0; j < nv; ++j)
  {
    for (unsigned i = 0; i < nu; ++i)
    {
      // blur: 3x3 binomial-ish kernel
      double a = 0.0, w = 0.0;
      for (int b = -1; b <= 1; ++b)
      {
        for (int c = -1; c <= 1; ++c)
        {
          const long   ii = std::min<long>(std::max<long>(i + c, 0), nu - 1);
          const long   jj = std::min<long>(std::max<long>(j + b, 0), nv - 1);
          const double k = (b == 0 ? 2.0 : 1.0) * (c == 0 ? 2.0 : 1.0);
          a += k * p[jj * nu + ii];
          w += k;
        }
      }
      const double line = a / w;
      // two energies: 60 % soft (mu x 1.3), 40 % hard (mu x 0.6)
      const double I = 0.6 * std::exp(-1.3 * line) + 0.4 * std::exp(-0.6 * line);
      const double counts = std::max(1.0, photons * I + std::sqrt(photons * I) * gauss(rng));
      out[j * nu + i] = static_cast<float>(-std::log(counts / photons));
    }
  }
  return img;
}
} // namespace vgtest

#endif
