/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkGradientImageSimilarity.h"
#include "itkMacro.h"

#include <cmath>
#include <vector>

namespace itk
{
namespace spinereg
{
GradientSimilarityEnum
GradientSimilarityFromString(const std::string & name)
{
  if (name == "gc" || name == "gradient-correlation")
  {
    return GradientSimilarityEnum::GradientCorrelation;
  }
  if (name == "gd" || name == "gradient-difference")
  {
    return GradientSimilarityEnum::GradientDifference;
  }
  if (name == "pi" || name == "pattern-intensity")
  {
    return GradientSimilarityEnum::PatternIntensity;
  }
  itkGenericExceptionMacro(<< "unknown gradient similarity \"" << name << "\" (gc, gd or pi)");
}

std::string
GradientSimilarityToString(GradientSimilarityEnum s)
{
  switch (s)
  {
    case GradientSimilarityEnum::GradientCorrelation:
      return "gc";
    case GradientSimilarityEnum::GradientDifference:
      return "gd";
    case GradientSimilarityEnum::PatternIntensity:
      return "pi";
  }
  return "?";
}

double
NormalizedCrossCorrelation(const float * a, const float * b, std::size_t n)
{
  double sa = 0, sb = 0, saa = 0, sbb = 0, sab = 0;
  for (std::size_t k = 0; k < n; ++k)
  {
    const double x = a[k], y = b[k];
    sa += x;
    sb += y;
    saa += x * x;
    sbb += y * y;
    sab += x * y;
  }
  const double N = static_cast<double>(n);
  const double va = saa - sa * sa / N, vb = sbb - sb * sb / N, cab = sab - sa * sb / N;
  if (!(va > 1e-30 * std::max(1.0, saa)) || !(vb > 1e-30 * std::max(1.0, sbb)))
  {
    return 0.0;
  }
  return cab / std::sqrt(va * vb);
}

namespace
{
double
LeastSquaresScale(const float * x, const float * i, std::size_t n)
{
  double xi = 0, ii = 0;
  for (std::size_t k = 0; k < n; ++k)
  {
    xi += static_cast<double>(x[k]) * i[k];
    ii += static_cast<double>(i[k]) * i[k];
  }
  return ii > 0.0 ? xi / ii : 0.0;
}

double
Variance(const float * x, std::size_t n)
{
  double s = 0, ss = 0;
  for (std::size_t k = 0; k < n; ++k)
  {
    s += x[k];
    ss += static_cast<double>(x[k]) * x[k];
  }
  return std::max(0.0, ss / n - (s / n) * (s / n));
}

double
GradientDifference1(const float * i, const float * x, std::size_t n)
{
  const double A = Variance(x, n);
  if (!(A > 0.0))
  {
    return 0.0;
  }
  const double s = LeastSquaresScale(x, i, n);
  double       acc = 0.0;
  for (std::size_t k = 0; k < n; ++k)
  {
    const double d = x[k] - s * i[k];
    acc += A / (A + d * d);
  }
  return acc / static_cast<double>(n);
}

double
PatternIntensity1(const float * i, const float * x, unsigned nx, unsigned ny, double sigmaFactor)
{
  const std::size_t n = static_cast<std::size_t>(nx) * ny;
  const double      sx = std::sqrt(Variance(x, n));
  if (!(sx > 0.0))
  {
    return 0.0;
  }
  const double        sigma2 = (sigmaFactor * sx) * (sigmaFactor * sx);
  const double        s = LeastSquaresScale(x, i, n);
  std::vector<double> d(n);
  for (std::size_t k = 0; k < n; ++k)
  {
    d[k] = x[k] - s * i[k];
  }
  constexpr int r = 3;
  double        acc = 0.0;
  double        count = 0.0;
  for (long y = 0; y < static_cast<long>(ny); ++y)
  {
    for (long xx = 0; xx < static_cast<long>(nx); ++xx)
    {
      const double dp = d[y * nx + xx];
      for (int b = -r; b <= r; ++b)
      {
        const long yy = y + b;
        if (yy < 0 || yy >= static_cast<long>(ny))
        {
          continue;
        }
        for (int a = -r; a <= r; ++a)
        {
          if ((a == 0 && b == 0) || a * a + b * b > r * r)
          {
            continue;
          }
          const long x2 = xx + a;
          if (x2 < 0 || x2 >= static_cast<long>(nx))
          {
            continue;
          }
          const double q = dp - d[yy * nx + x2];
          acc += sigma2 / (sigma2 + q * q);
          count += 1.0;
        }
      }
    }
  }
  return count > 0.0 ? acc / count : 0.0;
}
} // namespace

double
ComputeGradientSimilarity(GradientSimilarityEnum type,
                          const float *          iu,
                          const float *          iv,
                          const float *          xu,
                          const float *          xv,
                          unsigned int           nx,
                          unsigned int           ny,
                          double                 sigmaFactor)
{
  const std::size_t n = static_cast<std::size_t>(nx) * ny;
  if (n == 0)
  {
    itkGenericExceptionMacro(<< "gradient similarity of empty images");
  }
  switch (type)
  {
    case GradientSimilarityEnum::GradientCorrelation:
      return 0.5 * (NormalizedCrossCorrelation(iu, xu, n) + NormalizedCrossCorrelation(iv, xv, n));
    case GradientSimilarityEnum::GradientDifference:
      return 0.5 * (GradientDifference1(iu, xu, n) + GradientDifference1(iv, xv, n));
    case GradientSimilarityEnum::PatternIntensity:
      return 0.5 * (PatternIntensity1(iu, xu, nx, ny, sigmaFactor) + PatternIntensity1(iv, xv, nx, ny, sigmaFactor));
  }
  return 0.0;
}

} // namespace spinereg
} // namespace itk
