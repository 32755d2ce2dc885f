/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkSpineRegNumerics_h
#define itkSpineRegNumerics_h

#include "itkMatrix.h"
#include "itkVector.h"

#include <algorithm>
#include <cmath>

/** Small numerics shared by the hot loops of several modules: 3x3 matrices as
 * row-major double[9], an image's index-to-physical matrix, and trilinear
 * sampling of a float buffer. Header-only and inline: the callers are inner
 * loops. */
namespace itk
{
namespace spinereg
{
/** c = a b (3x3, row-major). */
inline void
Mat3Mul(const double * a, const double * b, double * c)
{
  for (int i = 0; i < 3; ++i)
  {
    for (int j = 0; j < 3; ++j)
    {
      c[3 * i + j] = a[3 * i] * b[j] + a[3 * i + 1] * b[3 + j] + a[3 * i + 2] * b[6 + j];
    }
  }
}

/** r = a v (3x3 times 3-vector). */
inline void
Mat3Vec(const double * a, const double * v, double * r)
{
  for (int i = 0; i < 3; ++i)
  {
    r[i] = a[3 * i] * v[0] + a[3 * i + 1] * v[1] + a[3 * i + 2] * v[2];
  }
}

/** inv = m^-1; false (inv untouched) where m is singular relative to its
 * largest entry or not finite. */
inline bool
Mat3Inverse(const double * m, double * inv)
{
  const double det =
    m[0] * (m[4] * m[8] - m[5] * m[7]) - m[1] * (m[3] * m[8] - m[5] * m[6]) + m[2] * (m[3] * m[7] - m[4] * m[6]);
  double scale = 0.0;
  for (int i = 0; i < 9; ++i)
  {
    scale = std::max(scale, std::abs(m[i]));
  }
  if (!(std::abs(det) > 1e-12 * scale * scale * scale) || !std::isfinite(det))
  {
    return false;
  }
  inv[0] = (m[4] * m[8] - m[5] * m[7]) / det;
  inv[1] = (m[2] * m[7] - m[1] * m[8]) / det;
  inv[2] = (m[1] * m[5] - m[2] * m[4]) / det;
  inv[3] = (m[5] * m[6] - m[3] * m[8]) / det;
  inv[4] = (m[0] * m[8] - m[2] * m[6]) / det;
  inv[5] = (m[2] * m[3] - m[0] * m[5]) / det;
  inv[6] = (m[3] * m[7] - m[4] * m[6]) / det;
  inv[7] = (m[1] * m[6] - m[0] * m[7]) / det;
  inv[8] = (m[0] * m[4] - m[1] * m[3]) / det;
  return true;
}

/** m = direction * diag(spacing): continuous index to physical offset from
 * the origin (row-major). */
inline void
IndexToPhysicalMatrix(const Matrix<double, 3, 3> & d, const Vector<double, 3> & s, double * m)
{
  for (int i = 0; i < 3; ++i)
  {
    for (int j = 0; j < 3; ++j)
    {
      m[3 * i + j] = d(i, j) * s[j];
    }
  }
}

/** Euclidean norm of a 3-vector. */
inline double
Norm3(const Vector<double, 3> & v)
{
  return std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
}

/** Trilinear interpolation in the cell with lower corner (i0, i1, i2) at
 * fractions (c - i) of continuous index c of a buffer with strides st; the
 * cell must lie in the buffer. */
inline float
InterpolateInCell(const float * buf, const long * st, long i0, long i1, long i2, float c0, float c1, float c2)
{
  const float   f0 = c0 - i0;
  const float   f1 = c1 - i1;
  const float   f2 = c2 - i2;
  const float * p = buf + i0 + i1 * st[1] + i2 * st[2];
  const long    s1 = st[1], s2 = st[2];
  const float   a00 = p[0] + f0 * (p[1] - p[0]);
  const float   a10 = p[s1] + f0 * (p[s1 + 1] - p[s1]);
  const float   a01 = p[s2] + f0 * (p[s2 + 1] - p[s2]);
  const float   a11 = p[s1 + s2] + f0 * (p[s1 + s2 + 1] - p[s1 + s2]);
  const float   b0 = a00 + f1 * (a10 - a00);
  const float   b1 = a01 + f1 * (a11 - a01);
  return b0 + f2 * (b1 - b0);
}

/** Trilinear sample with edge clamping; `inside` = the point lies in the
 * buffer's extent (continuous index within [-0.5, n - 0.5)). `hi` = n - 1,
 * `cell` = n - 2 (the last cell's lower corner). A point with 0 <= c < n - 1
 * on every axis (no clamping needed, inside) takes the short path: same value. */
inline float
SampleTrilinear(const float * buf,
                const float * hi,
                const long *  cell,
                const long *  st,
                float         c0,
                float         c1,
                float         c2,
                bool &        inside)
{
  if (c0 >= 0.0f && c0 < hi[0] && c1 >= 0.0f && c1 < hi[1] && c2 >= 0.0f && c2 < hi[2])
  {
    inside = true;
    return InterpolateInCell(buf, st, static_cast<long>(c0), static_cast<long>(c1), static_cast<long>(c2), c0, c1, c2);
  }
  inside = c0 >= -0.5f && c0 < hi[0] + 0.5f && c1 >= -0.5f && c1 < hi[1] + 0.5f && c2 >= -0.5f && c2 < hi[2] + 0.5f;
  c0 = std::min(std::max(c0, 0.0f), hi[0]);
  c1 = std::min(std::max(c1, 0.0f), hi[1]);
  c2 = std::min(std::max(c2, 0.0f), hi[2]);
  return InterpolateInCell(buf,
                           st,
                           std::min(static_cast<long>(c0), cell[0]),
                           std::min(static_cast<long>(c1), cell[1]),
                           std::min(static_cast<long>(c2), cell[2]),
                           c0,
                           c1,
                           c2);
}
} // namespace spinereg
} // namespace itk

#endif
