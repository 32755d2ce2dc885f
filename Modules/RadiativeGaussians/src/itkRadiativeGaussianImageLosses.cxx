/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkRadiativeGaussianImageLosses.h"

#include <cmath>
#include <limits>
#include <stdexcept>

namespace itk
{
namespace radgs
{
namespace
{
size_t
Count(const Dims & d)
{
  return static_cast<size_t>(d[0]) * d[1] * d[2];
}

// Box mean along axis a, "valid" part only: out has dims[a] - 2r along a.
void
BoxAxis(const std::vector<double> & in, const Dims & din, int a, int r, std::vector<double> & out)
{
  Dims dout = din;
  dout[a] -= 2 * r;
  out.assign(Count(dout), 0.0);
  const size_t stride = a == 0 ? 1 : (a == 1 ? static_cast<size_t>(din[0]) : static_cast<size_t>(din[0]) * din[1]);
  const double w = 1.0 / (2 * r + 1);
  size_t       o = 0;
  for (int k = 0; k < dout[2]; ++k)
  {
    for (int j = 0; j < dout[1]; ++j)
    {
      for (int i = 0; i < dout[0]; ++i, ++o)
      {
        const size_t base =
          static_cast<size_t>(i) + din[0] * (static_cast<size_t>(j) + static_cast<size_t>(din[1]) * k);
        double s = 0.0;
        for (int t = 0; t <= 2 * r; ++t)
        {
          s += in[base + t * stride];
        }
        out[o] = s * w;
      }
    }
  }
}

// Adjoint of BoxAxis: in has dims dout, out has dims din (dout with 2r added along a).
void
BoxAxisAdjoint(const std::vector<double> & in, const Dims & dout, int a, int r, std::vector<double> & out)
{
  Dims din = dout;
  din[a] += 2 * r;
  out.assign(Count(din), 0.0);
  const size_t stride = a == 0 ? 1 : (a == 1 ? static_cast<size_t>(din[0]) : static_cast<size_t>(din[0]) * din[1]);
  const double w = 1.0 / (2 * r + 1);
  size_t       o = 0;
  for (int k = 0; k < dout[2]; ++k)
  {
    for (int j = 0; j < dout[1]; ++j)
    {
      for (int i = 0; i < dout[0]; ++i, ++o)
      {
        const size_t base =
          static_cast<size_t>(i) + din[0] * (static_cast<size_t>(j) + static_cast<size_t>(din[1]) * k);
        const double v = in[o] * w;
        for (int t = 0; t <= 2 * r; ++t)
        {
          out[base + t * stride] += v;
        }
      }
    }
  }
}

void
Box(const std::vector<double> & in, const Dims & d, const Dims & r, std::vector<double> & out)
{
  std::vector<double> a = in, b;
  Dims                cur = d;
  for (int ax = 0; ax < 3; ++ax)
  {
    BoxAxis(a, cur, ax, r[ax], b);
    cur[ax] -= 2 * r[ax];
    a.swap(b);
  }
  out.swap(a);
}

void
BoxAdjoint(const std::vector<double> & in, const Dims & dvalid, const Dims & r, std::vector<double> & out)
{
  std::vector<double> a = in, b;
  Dims                cur = dvalid;
  for (int ax = 2; ax >= 0; --ax)
  {
    BoxAxisAdjoint(a, cur, ax, r[ax], b);
    cur[ax] += 2 * r[ax];
    a.swap(b);
  }
  out.swap(a);
}
} // namespace

double
SSIM(const float * x, const float * y, const Dims & dims, int radius, double range, std::vector<double> * gradX)
{
  if (!(range > 0.0))
  {
    throw std::invalid_argument("SSIM: the data range must be positive");
  }
  Dims r, dv;
  for (int a = 0; a < 3; ++a)
  {
    r[a] = dims[a] > 1 ? radius : 0;
    dv[a] = dims[a] - 2 * r[a];
    if (dv[a] < 1)
    {
      throw std::invalid_argument("SSIM: the image is smaller than one window");
    }
  }
  const size_t        n = Count(dims);
  std::vector<double> vx(n), vy(n), vxx(n), vyy(n), vxy(n);
  for (size_t k = 0; k < n; ++k)
  {
    vx[k] = x[k];
    vy[k] = y[k];
    vxx[k] = vx[k] * vx[k];
    vyy[k] = vy[k] * vy[k];
    vxy[k] = vx[k] * vy[k];
  }
  std::vector<double> mx, my, exx, eyy, exy;
  Box(vx, dims, r, mx);
  Box(vy, dims, r, my);
  Box(vxx, dims, r, exx);
  Box(vyy, dims, r, eyy);
  Box(vxy, dims, r, exy);
  const double        C1 = std::pow(0.01 * range, 2), C2 = std::pow(0.03 * range, 2);
  const size_t        K = mx.size();
  double              sum = 0.0;
  std::vector<double> dmu, dexx, dexy;
  if (gradX)
  {
    dmu.resize(K);
    dexx.resize(K);
    dexy.resize(K);
  }
  for (size_t m = 0; m < K; ++m)
  {
    const double ux = mx[m], uy = my[m];
    const double sxx = exx[m] - ux * ux, syy = eyy[m] - uy * uy, sxy = exy[m] - ux * uy;
    const double A1 = 2 * ux * uy + C1, A2 = 2 * sxy + C2, B1 = ux * ux + uy * uy + C1, B2 = sxx + syy + C2;
    const double S = A1 * A2 / (B1 * B2);
    sum += S;
    if (gradX)
    {
      dmu[m] = (2 * uy * (A2 - A1) / (B1 * B2) - 2 * ux * S * (1.0 / B1 - 1.0 / B2)) / K;
      dexx[m] = -S / B2 / K;
      dexy[m] = 2 * A1 / (B1 * B2) / K;
    }
  }
  if (gradX)
  {
    std::vector<double> a, b, c;
    BoxAdjoint(dmu, dv, r, a);
    BoxAdjoint(dexx, dv, r, b);
    BoxAdjoint(dexy, dv, r, c);
    gradX->resize(n);
    for (size_t k = 0; k < n; ++k)
    {
      (*gradX)[k] = a[k] + 2 * vx[k] * b[k] + vy[k] * c[k];
    }
  }
  return sum / K;
}

double
MeanAbsoluteError(const float * x, const float * y, const unsigned char * mask, size_t n, std::vector<double> * gradX)
{
  size_t count = 0;
  double sum = 0.0;
  for (size_t k = 0; k < n; ++k)
  {
    if (!mask || mask[k])
    {
      sum += std::abs(static_cast<double>(x[k]) - y[k]);
      ++count;
    }
  }
  if (gradX)
  {
    gradX->assign(n, 0.0);
    for (size_t k = 0; count && k < n; ++k)
    {
      if (!mask || mask[k])
      {
        const double d = static_cast<double>(x[k]) - y[k];
        (*gradX)[k] = (d > 0 ? 1.0 : (d < 0 ? -1.0 : 0.0)) / count;
      }
    }
  }
  return count ? sum / count : 0.0;
}

double
NormalizedCrossCorrelation(const float *         x,
                           const float *         y,
                           const unsigned char * mask,
                           size_t                n,
                           std::vector<double> * gradX)
{
  double sx = 0, sy = 0;
  size_t count = 0;
  for (size_t k = 0; k < n; ++k)
  {
    if (!mask || mask[k])
    {
      sx += x[k];
      sy += y[k];
      ++count;
    }
  }
  if (gradX)
  {
    gradX->assign(n, 0.0);
  }
  if (count < 2)
  {
    return 0.0;
  }
  const double mx = sx / count, my = sy / count;
  double       xx = 0, yy = 0, xy = 0;
  for (size_t k = 0; k < n; ++k)
  {
    if (!mask || mask[k])
    {
      const double a = x[k] - mx, b = y[k] - my;
      xx += a * a;
      yy += b * b;
      xy += a * b;
    }
  }
  if (!(xx > 0) || !(yy > 0))
  {
    return 0.0;
  }
  const double nx = std::sqrt(xx), ny = std::sqrt(yy);
  const double ncc = xy / (nx * ny);
  if (gradX)
  {
    // d/dx_k of sum(a b)/(|a||b|) with a = x - mean(x): the mean terms cancel
    // because sum(b) = 0 and sum(a) = 0.
    for (size_t k = 0; k < n; ++k)
    {
      if (!mask || mask[k])
      {
        const double a = x[k] - mx, b = y[k] - my;
        (*gradX)[k] = b / (nx * ny) - ncc * a / xx;
      }
    }
  }
  return ncc;
}

double
TotalVariation(const float *                 x,
               const Dims &                  dims,
               const std::array<double, 3> & spacing,
               double                        eps,
               std::vector<double> *         gradX)
{
  const size_t n = Count(dims);
  const size_t stride[3] = { 1, static_cast<size_t>(dims[0]), static_cast<size_t>(dims[0]) * dims[1] };
  if (gradX)
  {
    gradX->assign(n, 0.0);
  }
  double sum = 0.0;
  size_t o = 0;
  for (int k = 0; k < dims[2]; ++k)
  {
    for (int j = 0; j < dims[1]; ++j)
    {
      for (int i = 0; i < dims[0]; ++i, ++o)
      {
        const int idx[3] = { i, j, k };
        double    g[3] = { 0, 0, 0 };
        double    q = eps * eps;
        for (int a = 0; a < 3; ++a)
        {
          if (idx[a] + 1 < dims[a])
          {
            g[a] = (static_cast<double>(x[o + stride[a]]) - x[o]) / spacing[a];
            q += g[a] * g[a];
          }
        }
        const double t = std::sqrt(q);
        sum += t;
        if (gradX)
        {
          for (int a = 0; a < 3; ++a)
          {
            if (idx[a] + 1 < dims[a])
            {
              const double d = g[a] / (t * spacing[a] * n);
              (*gradX)[o + stride[a]] += d;
              (*gradX)[o] -= d;
            }
          }
        }
      }
    }
  }
  return sum / n;
}

double
PSNR(const float * x, const float * y, size_t n, double range)
{
  double se = 0.0;
  for (size_t k = 0; k < n; ++k)
  {
    const double d = static_cast<double>(x[k]) - y[k];
    se += d * d;
  }
  const double mse = se / std::max<size_t>(n, 1);
  if (mse <= 0.0)
  {
    return std::numeric_limits<double>::infinity();
  }
  return 10.0 * std::log10(range * range / mse);
}

} // namespace radgs
} // namespace itk
