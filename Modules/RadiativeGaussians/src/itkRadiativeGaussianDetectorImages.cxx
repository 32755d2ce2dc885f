/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkRadiativeGaussianDetectorImages.h"
#include "itkRadiativeGaussianPredictor.h"
#include "itkSpineRegIO.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace itk
{
XRayViewGeometry
CoarsenView(const XRayViewGeometry & view, unsigned int factor)
{
  view.Validate();
  if (factor <= 1)
  {
    return view;
  }
  XRayViewGeometry::PointType origin = view.GetDetectorOrigin();
  const double                shift = (factor - 1) / 2.0;
  for (int d = 0; d < 3; ++d)
  {
    origin[d] +=
      shift * (view.GetSpacing()[0] * view.GetDetectorU()[d] + view.GetSpacing()[1] * view.GetDetectorV()[d]);
  }
  XRayViewGeometry::SpacingType spacing = view.GetSpacing() * static_cast<double>(factor);
  XRayViewGeometry::SizeType    size;
  for (int d = 0; d < 2; ++d)
  {
    size[d] = view.GetSize()[d] / factor;
    if (size[d] == 0)
    {
      itkGenericExceptionMacro(<< "CoarsenView: factor " << factor << " is larger than the detector");
    }
  }
  return XRayViewGeometry(
    view.GetSource(), origin, view.GetDetectorU(), view.GetDetectorV(), spacing, size, view.GetIntensity());
}

spinereg::ProjectionImageType::Pointer
CoarsenProjection(const spinereg::ProjectionImageType * image, unsigned int factor)
{
  if (!image)
  {
    itkGenericExceptionMacro(<< "CoarsenProjection: null image");
  }
  const auto in = image->GetBufferedRegion().GetSize();
  factor = std::max(1u, factor);
  Size<2> size = { { in[0] / factor, in[1] / factor } };
  if (size[0] == 0 || size[1] == 0)
  {
    itkGenericExceptionMacro(<< "CoarsenProjection: factor " << factor << " is larger than the image");
  }
  auto out = spinereg::ProjectionImageType::New();
  out->SetRegions(size);
  auto spacing = image->GetSpacing();
  spacing[0] *= factor;
  spacing[1] *= factor;
  out->SetSpacing(spacing);
  out->Allocate();
  out->FillBuffer(0.0f);
  const float * p = image->GetBufferPointer();
  float *       q = out->GetBufferPointer();
  const double  w = 1.0 / (factor * factor);
  for (SizeValueType y = 0; y < size[1] * factor; ++y)
  {
    for (SizeValueType x = 0; x < size[0] * factor; ++x)
    {
      q[(y / factor) * size[0] + x / factor] += static_cast<float>(w * p[y * in[0] + x]);
    }
  }
  return out;
}

namespace radiative_gaussian_detail
{
RadiativeGaussianSet
Blurred(const RadiativeGaussianSet & set, double b)
{
  RadiativeGaussianSet out = set;
  for (unsigned i = 0; i < out.GetNumberOfGaussians(); ++i)
  {
    double *     p = out.GetGaussianParameters(i);
    const double s0 = std::exp(p[8] + p[9] + p[10]);
    for (int k = 8; k < 11; ++k)
    {
      p[k] = 0.5 * std::log(std::exp(2 * p[k]) + b * b);
    }
    // Keep the total mass: rho sigma1 sigma2 sigma3 constant.
    p[0] *= s0 / std::exp(p[8] + p[9] + p[10]);
  }
  return out;
}

spinereg::ProjectionImageType::Pointer
ToLineIntegral(const spinereg::ProjectionImageType * image, const XRayViewGeometry & view)
{
  spinereg::CheckImageIsUsable(image, "X-ray");
  view.CheckImageMatches(image, "X-ray");
  auto out = spinereg::ProjectionImageType::New();
  out->SetRegions(image->GetBufferedRegion().GetSize());
  out->SetSpacing(image->GetSpacing());
  out->Allocate();
  const size_t  n = image->GetBufferedRegion().GetNumberOfPixels();
  const float * p = image->GetBufferPointer();
  float *       q = out->GetBufferPointer();
  if (view.GetIntensity() == XRayViewGeometry::IntensityType::Raw)
  {
    const float I0 = *std::max_element(p, p + n);
    if (!(I0 > 0.0f))
    {
      itkGenericExceptionMacro(<< "a raw X-ray has no positive intensity");
    }
    for (size_t k = 0; k < n; ++k)
    {
      q[k] = -std::log(std::max(p[k], 1e-6f * I0) / I0);
    }
  }
  else
  {
    std::copy(p, p + n, q);
  }
  return out;
}

Rect
ProjectBox(const XRayViewGeometry & view, const std::array<double, 3> & lo, const std::array<double, 3> & hi)
{
  double iMin = std::numeric_limits<double>::infinity(), iMax = -iMin, jMin = iMin, jMax = -iMin;
  for (int c = 0; c < 8; ++c)
  {
    XRayViewGeometry::PointType x;
    for (int d = 0; d < 3; ++d)
    {
      x[d] = ((c >> d) & 1) ? hi[d] : lo[d];
    }
    double i = 0, j = 0;
    if (!view.Project(x, i, j))
    {
      itkGenericExceptionMacro(<< "the vertebra's region is behind the X-ray source of a view");
    }
    iMin = std::min(iMin, i);
    iMax = std::max(iMax, i);
    jMin = std::min(jMin, j);
    jMax = std::max(jMax, j);
  }
  Rect r;
  r.I0 = static_cast<int>(std::max(0.0, std::ceil(iMin)));
  r.I1 = static_cast<int>(std::min(static_cast<double>(view.GetSize()[0]) - 1, std::floor(iMax)));
  r.J0 = static_cast<int>(std::max(0.0, std::ceil(jMin)));
  r.J1 = static_cast<int>(std::min(static_cast<double>(view.GetSize()[1]) - 1, std::floor(jMax)));
  return r;
}

std::vector<std::vector<double>>
BackgroundBasis(const std::vector<unsigned char> & mask, int nu, const Rect & r)
{
  const size_t                     n = mask.size();
  std::vector<std::vector<double>> Q;
  const double                     ci = 0.5 * (r.I0 + r.I1), cj = 0.5 * (r.J0 + r.J1);
  const double                     si = std::max(1.0, 0.5 * (r.I1 - r.I0)), sj = std::max(1.0, 0.5 * (r.J1 - r.J0));
  for (int term = 0; term < 6; ++term)
  {
    std::vector<double> b(n, 0.0);
    for (size_t k = 0; k < n; ++k)
    {
      if (!mask[k])
      {
        continue;
      }
      const double x = (static_cast<double>(k % nu) - ci) / si, y = (static_cast<double>(k / nu) - cj) / sj;
      const double t[6] = { 1.0, x, y, x * x, x * y, y * y };
      b[k] = t[term];
    }
    for (const auto & q : Q) // modified Gram-Schmidt
    {
      double d = 0;
      for (size_t k = 0; k < n; ++k)
      {
        d += q[k] * b[k];
      }
      for (size_t k = 0; k < n; ++k)
      {
        b[k] -= d * q[k];
      }
    }
    double nn = 0;
    for (double x : b)
    {
      nn += x * x;
    }
    if (nn > 1e-9)
    {
      for (double & x : b)
      {
        x /= std::sqrt(nn);
      }
      Q.push_back(std::move(b));
    }
  }
  return Q;
}

void
AddPixelDifferencesAdjoint(const std::vector<double> & gx,
                           const std::vector<double> & gy,
                           int                         nu,
                           const Rect &                r,
                           double                      scale,
                           float *                     u)
{
  for (int j = r.J0; j <= r.J1; ++j)
  {
    for (int i = r.I0; i <= r.I1; ++i)
    {
      const size_t k = static_cast<size_t>(j) * nu + i;
      if (i < r.I1)
      {
        u[k + 1] += static_cast<float>(scale * gx[k]);
        u[k] -= static_cast<float>(scale * gx[k]);
      }
      if (j < r.J1)
      {
        u[k + nu] += static_cast<float>(scale * gy[k]);
        u[k] -= static_cast<float>(scale * gy[k]);
      }
    }
  }
}

} // namespace radiative_gaussian_detail
} // namespace itk
