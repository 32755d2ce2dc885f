/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkUltrasoundSimulationKernel.h"

#include "itkMatrixOffsetTransformBase.h"
#include "itkMath.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <type_traits>

#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#  include <immintrin.h>
#endif

namespace itk
{
namespace spinereg
{
namespace
{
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

inline void
Mat3Vec(const double * a, const double * v, double * r)
{
  for (int i = 0; i < 3; ++i)
  {
    r[i] = a[3 * i] * v[0] + a[3 * i + 1] * v[1] + a[3 * i + 2] * v[2];
  }
}

bool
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

void
IndexToPhysicalMatrix(const ImageBase<3>::DirectionType & d, const ImageBase<3>::SpacingType & s, double * m)
{
  for (int i = 0; i < 3; ++i)
  {
    for (int j = 0; j < 3; ++j)
    {
      m[3 * i + j] = d(i, j) * s[j];
    }
  }
}

double
Norm(const Vector<double, 3> & v)
{
  return std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
}

/** Trilinear interpolation in the cell with lower corner (i0, i1, i2) at
 * fractions (c - i) of continuous index c; the cell must lie in the buffer. */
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

/** Prefetches the four CT rows (y, y + 1) x (z, z + 1) of the cell at q. */
inline void
PrefetchCell(const float * q, long s1, long s2)
{
#if defined(__GNUC__) || defined(__clang__)
  __builtin_prefetch(q);
  __builtin_prefetch(q + s1);
  __builtin_prefetch(q + s2);
  __builtin_prefetch(q + s1 + s2);
#else
  (void)q;
  (void)s1;
  (void)s2;
#endif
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

#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#  define SPINEREG_US_AVX2 1
#endif

/** Moments of the AVX2 march blocks: 4 double lanes per sum, each lane
 * summed in a fixed order, added to an LC2Moments (AddTo) once per marched
 * column of rows. Counts are exact. */
struct LC2MomentLanes
{
  enum
  {
    Sp,
    SR,
    Spp,
    SpR,
    SRR,
    SU,
    SUp,
    SUR,
    SUU,
    OccSU,
    OccSUU,
    BoneSU,
    BoneSUU,
    NumberOfSums
  };
  alignas(32) double S[NumberOfSums][4] = {};
  double N{ 0 }, OccN{ 0 }, BoneN{ 0 };

  void
  AddTo(LC2Moments & m) const
  {
    auto       sum = [this](int k) { return (S[k][0] + S[k][1]) + (S[k][2] + S[k][3]); };
    LC2Moments l;
    l.N = N;
    l.Sp = sum(Sp);
    l.SR = sum(SR);
    l.Spp = sum(Spp);
    l.SpR = sum(SpR);
    l.SRR = sum(SRR);
    l.SU = sum(SU);
    l.SUp = sum(SUp);
    l.SUR = sum(SUR);
    l.SUU = sum(SUU);
    l.OccN = OccN;
    l.OccSU = sum(OccSU);
    l.OccSUU = sum(OccSUU);
    l.BoneN = BoneN;
    l.BoneSU = sum(BoneSU);
    l.BoneSUU = sum(BoneSUU);
    m += l;
  }
};


#ifdef SPINEREG_US_AVX2
#  define SPINEREG_AVX2_INLINE __attribute__((target("avx2"), always_inline)) inline
// AVX2 paths (target attribute + run-time check; the default build has no
// -march flags). No FMA is enabled in them, so every sum and product rounds as
// in the scalar code: the same values bit for bit.

/** One row of the affine resampling: continuous CT index c(i0) = cs + d i0
 * (double, rounded to float as the scalar loop does) for i0 in [lo, hi). */
struct ResampleRowArgs
{
  const float *   CT;
  long            Stride1, Stride2;
  const float *   Hi;   // n - 1 per axis
  const long *    Cell; // n - 2 per axis
  const long *    Strides;
  double          Start[3];
  double          Step[3];
  float *         HU;
  unsigned char * Overlap;
};

/** q[off[j]] and q[off[j] + 1] for the 8 lanes j (offLo: lanes 0-3, offHi: 4-7). */
SPINEREG_AVX2_INLINE void
PairGatherAVX2(const float * q, __m128i offLo, __m128i offHi, __m256 & first, __m256 & second)
{
  const double * d = reinterpret_cast<const double *>(q);
  // Pairs: lo = (x0, y0, x1, y1 | x2, y2, x3, y3), hi likewise for lanes 4-7.
  // (The masked form with a zero source: GCC 12 warns about the plain one's undefined source.)
  const __m256d all = _mm256_castsi256_pd(_mm256_set1_epi64x(-1));
  const __m256  lo = _mm256_castpd_ps(_mm256_mask_i32gather_pd(_mm256_setzero_pd(), d, offLo, all, 4));
  const __m256  hi = _mm256_castpd_ps(_mm256_mask_i32gather_pd(_mm256_setzero_pd(), d, offHi, all, 4));
  // (x0, x1, x4, x5 | x2, x3, x6, x7) -> lanes in order.
  const __m256d x = _mm256_castps_pd(_mm256_shuffle_ps(lo, hi, _MM_SHUFFLE(2, 0, 2, 0)));
  const __m256d y = _mm256_castps_pd(_mm256_shuffle_ps(lo, hi, _MM_SHUFFLE(3, 1, 3, 1)));
  first = _mm256_castpd_ps(_mm256_permute4x64_pd(x, _MM_SHUFFLE(3, 1, 2, 0)));
  second = _mm256_castpd_ps(_mm256_permute4x64_pd(y, _MM_SHUFFLE(3, 1, 2, 0)));
}

__attribute__((target("avx2"))) void
ResampleRowAVX2(const ResampleRowArgs & a, long lo, long hi)
{
  const __m256d step0 = _mm256_set1_pd(a.Step[0]), step1 = _mm256_set1_pd(a.Step[1]), step2 = _mm256_set1_pd(a.Step[2]);
  const __m256d start0 = _mm256_set1_pd(a.Start[0]), start1 = _mm256_set1_pd(a.Start[1]),
                start2 = _mm256_set1_pd(a.Start[2]);
  const __m256  zero = _mm256_setzero_ps();
  const __m256  hi0 = _mm256_set1_ps(a.Hi[0]), hi1 = _mm256_set1_ps(a.Hi[1]), hi2 = _mm256_set1_ps(a.Hi[2]);
  const __m256i s1 = _mm256_set1_epi32(static_cast<int>(a.Stride1)),
                s2 = _mm256_set1_epi32(static_cast<int>(a.Stride2));
  const __m256d lane4 = _mm256_set_pd(3.0, 2.0, 1.0, 0.0);
  const float * p000 = a.CT;
  const float * p010 = a.CT + a.Stride1;
  const float * p001 = a.CT + a.Stride2;
  const float * p011 = a.CT + a.Stride1 + a.Stride2;
  long          i0 = lo;
  for (; i0 + 8 <= hi; i0 += 8)
  {
    // i0 + lane as doubles (exact), then c = start + step * i (as the scalar loop).
    const __m256d iLo = _mm256_add_pd(_mm256_set1_pd(static_cast<double>(i0)), lane4);
    const __m256d iHi = _mm256_add_pd(_mm256_set1_pd(static_cast<double>(i0 + 4)), lane4);
    const __m256  c0 =
      _mm256_insertf128_ps(_mm256_castps128_ps256(_mm256_cvtpd_ps(_mm256_add_pd(start0, _mm256_mul_pd(step0, iLo)))),
                           _mm256_cvtpd_ps(_mm256_add_pd(start0, _mm256_mul_pd(step0, iHi))),
                           1);
    const __m256 c1 =
      _mm256_insertf128_ps(_mm256_castps128_ps256(_mm256_cvtpd_ps(_mm256_add_pd(start1, _mm256_mul_pd(step1, iLo)))),
                           _mm256_cvtpd_ps(_mm256_add_pd(start1, _mm256_mul_pd(step1, iHi))),
                           1);
    const __m256 c2 =
      _mm256_insertf128_ps(_mm256_castps128_ps256(_mm256_cvtpd_ps(_mm256_add_pd(start2, _mm256_mul_pd(step2, iLo)))),
                           _mm256_cvtpd_ps(_mm256_add_pd(start2, _mm256_mul_pd(step2, iHi))),
                           1);
    const __m256 in = _mm256_and_ps(
      _mm256_and_ps(_mm256_and_ps(_mm256_cmp_ps(c0, zero, _CMP_GE_OQ), _mm256_cmp_ps(c0, hi0, _CMP_LT_OQ)),
                    _mm256_and_ps(_mm256_cmp_ps(c1, zero, _CMP_GE_OQ), _mm256_cmp_ps(c1, hi1, _CMP_LT_OQ))),
      _mm256_and_ps(_mm256_cmp_ps(c2, zero, _CMP_GE_OQ), _mm256_cmp_ps(c2, hi2, _CMP_LT_OQ)));
    if (_mm256_movemask_ps(in) != 0xff)
    {
      // Some lane needs the edge clamp: the scalar sample for all eight.
      alignas(32) float x[8], y[8], z[8];
      _mm256_store_ps(x, c0);
      _mm256_store_ps(y, c1);
      _mm256_store_ps(z, c2);
      for (int j = 0; j < 8; ++j)
      {
        bool inside;
        a.HU[i0 + j] = SampleTrilinear(a.CT, a.Hi, a.Cell, a.Strides, x[j], y[j], z[j], inside);
        a.Overlap[i0 + j] = inside ? 1 : 0;
      }
      continue;
    }
    const __m256i k0 = _mm256_cvttps_epi32(c0), k1 = _mm256_cvttps_epi32(c1), k2 = _mm256_cvttps_epi32(c2);
    const __m256  f0 = _mm256_sub_ps(c0, _mm256_cvtepi32_ps(k0));
    const __m256  f1 = _mm256_sub_ps(c1, _mm256_cvtepi32_ps(k1));
    const __m256  f2 = _mm256_sub_ps(c2, _mm256_cvtepi32_ps(k2));
    const __m256i off = _mm256_add_epi32(_mm256_add_epi32(k0, _mm256_mullo_epi32(k1, s1)), _mm256_mullo_epi32(k2, s2));
    // Each corner pair (x, x + 1) is one 8-byte load: 4-element gathers of
    // pairs for lanes 0-3 and 4-7, then split into the x and x + 1 corners.
    const __m128i offLo = _mm256_castsi256_si128(off), offHi = _mm256_extracti128_si256(off, 1);
    __m256        v000, v100, v010, v110, v001, v101, v011, v111;
    PairGatherAVX2(p000, offLo, offHi, v000, v100);
    PairGatherAVX2(p010, offLo, offHi, v010, v110);
    PairGatherAVX2(p001, offLo, offHi, v001, v101);
    PairGatherAVX2(p011, offLo, offHi, v011, v111);
    // The order of InterpolateInCell.
    const __m256 a00 = _mm256_add_ps(v000, _mm256_mul_ps(f0, _mm256_sub_ps(v100, v000)));
    const __m256 a10 = _mm256_add_ps(v010, _mm256_mul_ps(f0, _mm256_sub_ps(v110, v010)));
    const __m256 a01 = _mm256_add_ps(v001, _mm256_mul_ps(f0, _mm256_sub_ps(v101, v001)));
    const __m256 a11 = _mm256_add_ps(v011, _mm256_mul_ps(f0, _mm256_sub_ps(v111, v011)));
    const __m256 b0 = _mm256_add_ps(a00, _mm256_mul_ps(f1, _mm256_sub_ps(a10, a00)));
    const __m256 b1 = _mm256_add_ps(a01, _mm256_mul_ps(f1, _mm256_sub_ps(a11, a01)));
    _mm256_storeu_ps(a.HU + i0, _mm256_add_ps(b0, _mm256_mul_ps(f2, _mm256_sub_ps(b1, b0))));
    std::memset(a.Overlap + i0, 1, 8);
  }
  for (; i0 < hi; ++i0)
  {
    bool        inside;
    const float x = static_cast<float>(a.Start[0] + a.Step[0] * i0);
    const float y = static_cast<float>(a.Start[1] + a.Step[1] * i0);
    const float z = static_cast<float>(a.Start[2] + a.Step[2] * i0);
    a.HU[i0] = SampleTrilinear(a.CT, a.Hi, a.Cell, a.Strides, x, y, z, inside);
    a.Overlap[i0] = inside ? 1 : 0;
  }
}

/** One marched row along grid axis 0 (beam along axis 1 or 2, linear probe,
 * upstream = the same voxel of the previous slice). Pointers are offset to
 * the row: voxel ja is HU[ja], its beam state I[ja], O[ja]. */
struct MarchRowArgs
{
  const float *         HU;
  const unsigned char * Overlap;
  const unsigned char * Interior;
  const float *         Ultrasound; // null: no moments
  float *               Reflection; // outputs, each may be null
  float *               Mapped;
  unsigned char *       Label;
  const float *         IPrev;
  const float *         OPrev;
  float *               ICur;
  float *               OCur;
  long                  Stride1, Stride2, StrideK; // grid strides of axes 1, 2 and the sweep axis
  bool                  FirstSlice;
  // Oblique beam (not Aligned): the beam arriving at voxel ja is the bilinear
  // sample of the previous slice at (ja + UpA + wa, row b0 + wb), rows b0 and
  // b0 + 1 at IUp0/IUp1 (OUp0/OUp1), weights W00 = (1 - wb)(1 - wa), W01 =
  // (1 - wb) wa, W10 = wb (1 - wa), W11 = wb wa, summed in that order as the
  // scalar code does. Blocks only where that sample lies in the grid: ja in [VecLo, VecHi).
  bool          Aligned;
  long          UpA;
  const float * IUp0;
  const float * IUp1;
  const float * OUp0;
  const float * OUp1;
  float         W00, W01, W10, W11;
  long          VecLo, VecHi;
  bool          DiagonalG;
  float         G[9];
  float         Beam[3];
  float         Tau2, MuOffset, LogA, LogNorm, PScale, POffset;
};

/** sum[j] += xl[j] + xh[j]: block lanes j and j + 4 into lane j. */
SPINEREG_AVX2_INLINE void
AccumulateLanes(double * sum, __m256d xl, __m256d xh)
{
  _mm256_store_pd(sum, _mm256_add_pd(_mm256_add_pd(_mm256_load_pd(sum), xl), xh));
}

template <bool Tail>
SPINEREG_AVX2_INLINE __m256
LoadLanes(const float * q, __m256i lanes)
{
  return Tail ? _mm256_maskload_ps(q, lanes) : _mm256_loadu_ps(q);
}

template <bool Tail>
SPINEREG_AVX2_INLINE void
StoreLanes(float * q, __m256i lanes, __m256 x)
{
  if (Tail)
    _mm256_maskstore_ps(q, lanes, x);
  else
    _mm256_storeu_ps(q, x);
}

SPINEREG_AVX2_INLINE __m256
MatrixRowTimes(const float * G, __m256 gA, __m256 gB, __m256 gC)
{
  return _mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(_mm256_set1_ps(G[0]), gA), _mm256_mul_ps(_mm256_set1_ps(G[1]), gB)),
                       _mm256_mul_ps(_mm256_set1_ps(G[2]), gC));
}

/** Lanes 0-3 and 4-7 of a float vector as doubles. */
SPINEREG_AVX2_INLINE __m256d
LowAsDouble(__m256 v)
{
  return _mm256_cvtps_pd(_mm256_castps256_ps128(v));
}
SPINEREG_AVX2_INLINE __m256d
HighAsDouble(__m256 v)
{
  return _mm256_cvtps_pd(_mm256_extractf128_ps(v, 1));
}

/** One block of `valid` (1..8) voxels from ja on, all interior. With Tail,
 * the lanes from `valid` on are neither read nor written. */
template <bool Tail>
SPINEREG_AVX2_INLINE void
MarchBlockAVX2(const MarchRowArgs & a, long ja, int valid, LC2MomentLanes & acc)
{
  const __m256  half = _mm256_set1_ps(0.5f), one = _mm256_set1_ps(1.0f), zero = _mm256_setzero_ps();
  const __m256  quarter = _mm256_set1_ps(0.25f), two = _mm256_set1_ps(2.0f);
  const __m256i lanes = _mm256_cmpgt_epi32(_mm256_set1_epi32(valid), _mm256_set_epi32(7, 6, 5, 4, 3, 2, 1, 0));
  const float * hu = a.HU + ja;
  const long    s1 = a.Stride1, s2 = a.Stride2, sk = a.StrideK;
  const __m256  h = LoadLanes<Tail>(hu, lanes);
  const __m256  gA = _mm256_mul_ps(_mm256_sub_ps(LoadLanes<Tail>(hu + 1, lanes), LoadLanes<Tail>(hu - 1, lanes)), half);
  const __m256  gB =
    _mm256_mul_ps(_mm256_sub_ps(LoadLanes<Tail>(hu + s1, lanes), LoadLanes<Tail>(hu - s1, lanes)), half);
  const __m256 gC =
    _mm256_mul_ps(_mm256_sub_ps(LoadLanes<Tail>(hu + s2, lanes), LoadLanes<Tail>(hu - s2, lanes)), half);
  __m256        g0, g1, g2c;
  const float * G = a.G;
  if (a.DiagonalG)
  {
    g0 = _mm256_mul_ps(_mm256_set1_ps(G[0]), gA);
    g1 = _mm256_mul_ps(_mm256_set1_ps(G[4]), gB);
    g2c = _mm256_mul_ps(_mm256_set1_ps(G[8]), gC);
  }
  else
  {
    g0 = MatrixRowTimes(G, gA, gB, gC);
    g1 = MatrixRowTimes(G + 3, gA, gB, gC);
    g2c = MatrixRowTimes(G + 6, gA, gB, gC);
  }
  const __m256 g2 = _mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(g0, g0), _mm256_mul_ps(g1, g1)), _mm256_mul_ps(g2c, g2c));
  const __m256 mu = _mm256_max_ps(_mm256_add_ps(h, _mm256_set1_ps(a.MuOffset)), one);
  const __m256 mu2 = _mm256_mul_ps(mu, mu);
  __m256       Iup = one, Oup = zero;
  if (a.FirstSlice)
  {}
  else if (a.Aligned)
  {
    Iup = LoadLanes<Tail>(a.IPrev + ja, lanes);
    Oup = LoadLanes<Tail>(a.OPrev + ja, lanes);
  }
  else
  {
    const __m256 w00 = _mm256_set1_ps(a.W00), w01 = _mm256_set1_ps(a.W01), w10 = _mm256_set1_ps(a.W10),
                 w11 = _mm256_set1_ps(a.W11);
    const long o = ja + a.UpA;
    Iup = _mm256_mul_ps(w00, LoadLanes<Tail>(a.IUp0 + o, lanes));
    Iup = _mm256_add_ps(Iup, _mm256_mul_ps(w01, LoadLanes<Tail>(a.IUp0 + o + 1, lanes)));
    Iup = _mm256_add_ps(Iup, _mm256_mul_ps(w10, LoadLanes<Tail>(a.IUp1 + o, lanes)));
    Iup = _mm256_add_ps(Iup, _mm256_mul_ps(w11, LoadLanes<Tail>(a.IUp1 + o + 1, lanes)));
    Oup = _mm256_mul_ps(w00, LoadLanes<Tail>(a.OUp0 + o, lanes));
    Oup = _mm256_add_ps(Oup, _mm256_mul_ps(w01, LoadLanes<Tail>(a.OUp0 + o + 1, lanes)));
    Oup = _mm256_add_ps(Oup, _mm256_mul_ps(w10, LoadLanes<Tail>(a.OUp1 + o, lanes)));
    Oup = _mm256_add_ps(Oup, _mm256_mul_ps(w11, LoadLanes<Tail>(a.OUp1 + o + 1, lanes)));
  }
  const __m256 occ =
    _mm256_or_ps(_mm256_cmp_ps(Oup, half, _CMP_GE_OQ), _mm256_cmp_ps(Iup, _mm256_set1_ps(1e-6f), _CMP_NGT_UQ));
  const __m256 boneSide = _mm256_cmp_ps(
    _mm256_add_ps(LoadLanes<Tail>(hu - sk, lanes), LoadLanes<Tail>(hu + sk, lanes)), _mm256_mul_ps(two, h), _CMP_LE_OQ);
  const __m256 steep = _mm256_cmp_ps(g2, _mm256_set1_ps(a.Tau2), _CMP_GE_OQ);
  const __m256 opaque = _mm256_cmp_ps(_mm256_mul_ps(g2, quarter), mu2, _CMP_GE_OQ);
  const __m256 bone = _mm256_andnot_ps(occ, _mm256_and_ps(steep, _mm256_or_ps(opaque, boneSide)));
  const __m256 normal = _mm256_andnot_ps(_mm256_or_ps(occ, bone), _mm256_castsi256_ps(_mm256_set1_epi32(-1)));
  const __m256 inv4mu2 = _mm256_div_ps(quarter, mu2);
  const __m256 q = _mm256_mul_ps(g2, inv4mu2);
  const __m256 dg = _mm256_add_ps(
    _mm256_add_ps(_mm256_mul_ps(_mm256_set1_ps(a.Beam[0]), g0), _mm256_mul_ps(_mm256_set1_ps(a.Beam[1]), g1)),
    _mm256_mul_ps(_mm256_set1_ps(a.Beam[2]), g2c));
  const __m256 Rn = _mm256_and_ps(
    _mm256_cmp_ps(dg, zero, _CMP_GT_OQ),
    _mm256_mul_ps(Iup, _mm256_min_ps(_mm256_mul_ps(_mm256_mul_ps(dg, _mm256_sqrt_ps(g2)), inv4mu2), one)));
  const __m256 In = _mm256_mul_ps(Iup, _mm256_min_ps(_mm256_max_ps(_mm256_sub_ps(one, q), zero), one));
  const __m256 R = _mm256_or_ps(_mm256_and_ps(normal, Rn), _mm256_and_ps(bone, Iup));
  StoreLanes<Tail>(a.ICur + ja, lanes, _mm256_and_ps(normal, In));
  StoreLanes<Tail>(a.OCur + ja, lanes, _mm256_andnot_ps(normal, one));
  // log(1 + a R) / log(1 + a): the series below 0.01, log1p (scalar) above.
  const __m256 x = _mm256_mul_ps(_mm256_set1_ps(a.LogA), R);
  __m256       Rl = _mm256_mul_ps(
    x, _mm256_sub_ps(one, _mm256_mul_ps(x, _mm256_sub_ps(half, _mm256_mul_ps(x, _mm256_set1_ps(1.0f / 3.0f))))));
  const int big = _mm256_movemask_ps(_mm256_cmp_ps(x, _mm256_set1_ps(0.01f), _CMP_NLT_UQ));
  if (big)
  {
    alignas(32) float xs[8], rs[8];
    _mm256_store_ps(xs, x);
    _mm256_store_ps(rs, Rl);
    for (int j = 0; j < 8; ++j)
    {
      if (big & (1 << j))
      {
        rs[j] = std::log1p(xs[j]);
      }
    }
    Rl = _mm256_load_ps(rs);
  }
  Rl = _mm256_mul_ps(Rl, _mm256_set1_ps(a.LogNorm));
  const __m256 p = _mm256_add_ps(_mm256_mul_ps(_mm256_set1_ps(a.PScale), h), _mm256_set1_ps(a.POffset));
  if (a.Reflection)
  {
    StoreLanes<Tail>(a.Reflection + ja, lanes, Rl);
  }
  if (a.Mapped)
  {
    StoreLanes<Tail>(a.Mapped + ja, lanes, p);
  }
  // Overlap flags of the valid lanes as a lane mask.
  std::uint64_t ov8 = 0;
  if (Tail)
  {
    for (int j = 0; j < valid; ++j)
    {
      ov8 |= std::uint64_t(a.Overlap[ja + j]) << (8 * j);
    }
  }
  else
  {
    std::memcpy(&ov8, a.Overlap + ja, 8);
  }
  const __m256 ovm = _mm256_castsi256_ps(
    _mm256_cmpgt_epi32(_mm256_cvtepu8_epi32(_mm_cvtsi64_si128(static_cast<long long>(ov8))), _mm256_setzero_si256()));
  if (a.Label)
  {
    const int nm = _mm256_movemask_ps(normal), bm = _mm256_movemask_ps(bone);
    for (int j = 0; j < valid; ++j)
    {
      const unsigned char cls =
        (nm >> j) & 1 ? UltrasoundNormal : ((bm >> j) & 1 ? UltrasoundBoneInterface : UltrasoundOccluded);
      a.Label[ja + j] = a.Overlap[ja + j] ? cls : static_cast<unsigned char>(UltrasoundOutside);
    }
  }
  if (a.Ultrasound)
  {
    const __m256 u = LoadLanes<Tail>(a.Ultrasound + ja, lanes);
    const __m256 fit = _mm256_and_ps(normal, ovm);
    const __m256 bon = _mm256_and_ps(bone, ovm);
    const __m256 oc = _mm256_andnot_ps(_mm256_or_ps(normal, bone), ovm);
    acc.N += __builtin_popcount(_mm256_movemask_ps(fit));
    acc.BoneN += __builtin_popcount(_mm256_movemask_ps(bon));
    acc.OccN += __builtin_popcount(_mm256_movemask_ps(oc));
    // Lanes j and j + 4 as doubles; masked-off lanes are 0.
    const __m256  pf = _mm256_and_ps(p, fit), rf = _mm256_and_ps(Rl, fit), uf = _mm256_and_ps(u, fit);
    const __m256d pl = LowAsDouble(pf), ph = HighAsDouble(pf), rl = LowAsDouble(rf), rh = HighAsDouble(rf),
                  ul = LowAsDouble(uf), uh = HighAsDouble(uf);
    AccumulateLanes(acc.S[LC2MomentLanes::Sp], pl, ph);
    AccumulateLanes(acc.S[LC2MomentLanes::SR], rl, rh);
    AccumulateLanes(acc.S[LC2MomentLanes::SU], ul, uh);
    AccumulateLanes(acc.S[LC2MomentLanes::Spp], _mm256_mul_pd(pl, pl), _mm256_mul_pd(ph, ph));
    AccumulateLanes(acc.S[LC2MomentLanes::SpR], _mm256_mul_pd(pl, rl), _mm256_mul_pd(ph, rh));
    AccumulateLanes(acc.S[LC2MomentLanes::SRR], _mm256_mul_pd(rl, rl), _mm256_mul_pd(rh, rh));
    AccumulateLanes(acc.S[LC2MomentLanes::SUp], _mm256_mul_pd(ul, pl), _mm256_mul_pd(uh, ph));
    AccumulateLanes(acc.S[LC2MomentLanes::SUR], _mm256_mul_pd(ul, rl), _mm256_mul_pd(uh, rh));
    AccumulateLanes(acc.S[LC2MomentLanes::SUU], _mm256_mul_pd(ul, ul), _mm256_mul_pd(uh, uh));
    const __m256  uo = _mm256_and_ps(u, oc), ub = _mm256_and_ps(u, bon);
    const __m256d ol = LowAsDouble(uo), oh = HighAsDouble(uo), bl = LowAsDouble(ub), bh = HighAsDouble(ub);
    AccumulateLanes(acc.S[LC2MomentLanes::OccSU], ol, oh);
    AccumulateLanes(acc.S[LC2MomentLanes::OccSUU], _mm256_mul_pd(ol, ol), _mm256_mul_pd(oh, oh));
    AccumulateLanes(acc.S[LC2MomentLanes::BoneSU], bl, bh);
    AccumulateLanes(acc.S[LC2MomentLanes::BoneSUU], _mm256_mul_pd(bl, bl), _mm256_mul_pd(bh, bh));
  }
}

/** Marches [ja, end) of a row whose voxels are interior in runs: AVX2 blocks of
 * 8 (the last one of a run masked), the scalar `voxel` for every voxel that is
 * not interior (the mask's edge, the grid's). The blocks' moments go to `acc`. */
template <typename TScalarVoxel>
__attribute__((target("avx2"))) void
MarchRowAVX2(const MarchRowArgs & a, long ja, long end, LC2MomentLanes & acc, TScalarVoxel && voxel)
{
  const long vecLo = a.VecLo, vecHi = std::min(end, a.VecHi);
  for (; ja < end && ja < vecLo; ++ja)
  {
    voxel(ja);
  }
  while (ja < end)
  {
    // The run of interior voxels from ja.
    long run = ja;
    for (std::uint64_t w; run + 8 <= vecHi; run += 8)
    {
      std::memcpy(&w, a.Interior + run, 8);
      if (w != 0x0101010101010101ULL) // the flags are 0 or 1
      {
        break;
      }
    }
    while (run < vecHi && a.Interior[run])
    {
      ++run;
    }
    for (; ja + 8 <= run; ja += 8)
    {
      MarchBlockAVX2<false>(a, ja, 8, acc);
    }
    if (ja < run)
    {
      MarchBlockAVX2<true>(a, ja, static_cast<int>(run - ja), acc);
      ja = run;
    }
    for (; ja < end && (ja >= vecHi || !a.Interior[ja]); ++ja)
    {
      voxel(ja);
    }
  }
}
#endif
} // namespace

UltrasoundProbeGeometry
UltrasoundProbeGeometry::MakeLinear(const Vector<double, 3> & beamDirection)
{
  UltrasoundProbeGeometry g;
  g.Type = ProbeType::Linear;
  g.BeamDirection = beamDirection;
  return g;
}

void
UltrasoundProbeGeometry::Validate() const
{
  auto checkDirection = [](const Vector<double, 3> & v, const char * what) {
    const double n = Norm(v);
    if (!std::isfinite(n) || !(n > 1e-12))
    {
      itkGenericExceptionMacro(<< "ultrasound probe: the " << what << " has zero length or is not finite (" << v
                               << ")");
    }
  };
  if (Type == ProbeType::Linear)
  {
    checkDirection(BeamDirection, "beam direction");
    return;
  }
  checkDirection(Axis, "fan axis");
  checkDirection(LateralDirection, "fan lateral direction");
  const double c = std::abs(Axis * LateralDirection) / (Norm(Axis) * Norm(LateralDirection));
  if (c > 0.999)
  {
    itkGenericExceptionMacro(<< "ultrasound probe: the fan's lateral direction is parallel to its axis");
  }
  if (!(LateralHalfAngle > 0.0) || !(ElevationHalfAngle > 0.0) || !(LateralHalfAngle < 1.4) ||
      !(ElevationHalfAngle < 1.4))
  {
    itkGenericExceptionMacro(<< "ultrasound probe: fan half-angles must lie in (0, 1.4) rad; got " << LateralHalfAngle
                             << ", " << ElevationHalfAngle);
  }
  if (!(MaximumDepth > MinimumDepth) || !(MinimumDepth >= 0.0))
  {
    itkGenericExceptionMacro(<< "ultrasound probe: empty depth range [" << MinimumDepth << ", " << MaximumDepth << "]");
  }
  for (unsigned i = 0; i < 3; ++i)
  {
    if (!std::isfinite(Apex[i]))
    {
      itkGenericExceptionMacro(<< "ultrasound probe: the apex is not finite");
    }
  }
}

Vector<double, 3>
UltrasoundProbeGeometry::GetCentralBeamDirection() const
{
  Vector<double, 3> d = Type == ProbeType::Linear ? BeamDirection : Axis;
  d.Normalize();
  return d;
}

bool
UltrasoundProbeGeometry::IsInsideFieldOfView(const Point<double, 3> & x) const
{
  if (Type == ProbeType::Linear)
  {
    return true;
  }
  Vector<double, 3> ax = Axis / Norm(Axis);
  Vector<double, 3> lat = LateralDirection - ax * (LateralDirection * ax);
  lat /= Norm(lat);
  const Vector<double, 3> el = CrossProduct(ax, lat);
  const Vector<double, 3> v = x - Apex;
  const double            depth = Norm(v);
  if (depth < MinimumDepth || depth > MaximumDepth)
  {
    return false;
  }
  const double along = v * ax;
  if (!(along > 0.0))
  {
    return false;
  }
  return std::abs(std::atan2(v * lat, along)) <= LateralHalfAngle &&
         std::abs(std::atan2(v * el, along)) <= ElevationHalfAngle;
}

LC2EvaluationGrid
MakeLC2EvaluationGrid(const UltrasoundImageType *     us,
                      const UltrasoundMaskImageType * mask,
                      unsigned int                    shrink,
                      const std::string &             what)
{
  if (!us || shrink < 1)
  {
    itkGenericExceptionMacro(<< what << ": no ultrasound volume, or a shrink factor below 1");
  }
  const auto        usRegion = us->GetBufferedRegion();
  const auto        n = usRegion.GetSize();
  const long        s = shrink;
  LC2EvaluationGrid grid;
  for (unsigned d = 0; d < 3; ++d)
  {
    grid.Size[d] = std::max<SizeValueType>(1, n[d] / shrink);
    grid.Spacing[d] = us->GetSpacing()[d] * shrink;
  }
  {
    ContinuousIndex<double, 3> c;
    for (unsigned d = 0; d < 3; ++d)
    {
      c[d] = usRegion.GetIndex()[d] + 0.5 * (s - 1.0);
    }
    us->TransformContinuousIndexToPhysicalPoint(c, grid.Origin);
  }
  const long            e0 = grid.Size[0], e1 = grid.Size[1], e2 = grid.Size[2];
  const SizeValueType   ne = static_cast<SizeValueType>(e0) * e1 * e2;
  const float *         u = us->GetBufferPointer();
  const unsigned char * mk = mask ? mask->GetBufferPointer() : nullptr;
  grid.U.assign(ne, 0.0f);
  grid.Mask.assign(ne, 0);
  const long n0 = n[0], n1 = n[1], n2 = n[2];
  for (long k = 0; k < e2; ++k)
  {
    for (long j = 0; j < e1; ++j)
    {
      for (long i = 0; i < e0; ++i)
      {
        double sum = 0.0;
        long   cnt = 0, all = 0;
        for (long z = k * s; z < std::min<long>(n2, (k + 1) * s); ++z)
        {
          for (long y = j * s; y < std::min<long>(n1, (j + 1) * s); ++y)
          {
            for (long x = i * s; x < std::min<long>(n0, (i + 1) * s); ++x)
            {
              const SizeValueType v = x + n0 * (y + n1 * z);
              ++all;
              if (!mk || mk[v])
              {
                sum += u[v];
                ++cnt;
              }
            }
          }
        }
        const SizeValueType ev = i + e0 * (j + e1 * k);
        if (cnt > 0 && 2 * cnt >= all)
        {
          grid.U[ev] = static_cast<float>(sum / cnt);
          grid.Mask[ev] = 1;
        }
      }
    }
  }
  // Statistics of U over the evaluation mask.
  double sum = 0.0, sum2 = 0.0, cnt = 0.0;
  grid.UMax = -std::numeric_limits<double>::infinity();
  for (SizeValueType v = 0; v < ne; ++v)
  {
    if (grid.Mask[v])
    {
      sum += grid.U[v];
      sum2 += double(grid.U[v]) * grid.U[v];
      cnt += 1.0;
      grid.UMax = std::max(grid.UMax, double(grid.U[v]));
    }
  }
  if (cnt == 0.0)
  {
    itkGenericExceptionMacro(<< what << ": the ultrasound mask selects no voxel");
  }
  grid.UMean = sum / cnt;
  grid.UVariance = sum2 / cnt - grid.UMean * grid.UMean;
  if (!(grid.UVariance > 1e-8 * std::max(1.0, grid.UMean * grid.UMean)))
  {
    itkGenericExceptionMacro(<< what << ": the ultrasound volume has constant intensity (" << grid.UMean
                             << ") in its field of view; LC2 is undefined");
  }
  return grid;
}

void
UltrasoundSimulationKernel::SetCT(const CTImageType * ct)
{
  m_CT = ct;
  m_Prepared = false;
}

void
UltrasoundSimulationKernel::SetGrid(const ImageBase<3>::SizeType &      size,
                                    const ImageBase<3>::PointType &     origin,
                                    const ImageBase<3>::SpacingType &   spacing,
                                    const ImageBase<3>::DirectionType & direction)
{
  m_Size = size;
  m_Origin = origin;
  m_Spacing = spacing;
  m_Direction = direction;
  m_Prepared = false;
}

void
UltrasoundSimulationKernel::SetGridFromImage(const ImageBase<3> * image)
{
  if (!image)
  {
    itkGenericExceptionMacro(<< "ultrasound simulation: the reference grid image is null");
  }
  const auto region = image->GetLargestPossibleRegion();
  // A region not starting at 0: shift the origin so that buffer index 0 is voxel 0.
  ImageBase<3>::PointType origin;
  image->TransformIndexToPhysicalPoint(region.GetIndex(), origin);
  SetGrid(region.GetSize(), origin, image->GetSpacing(), image->GetDirection());
}

void
UltrasoundSimulationKernel::SetProbe(const UltrasoundProbeGeometry & probe)
{
  m_Probe = probe;
  m_Prepared = false;
}

void
UltrasoundSimulationKernel::SetParameters(const UltrasoundSimulationParameters & parameters)
{
  m_Parameters = parameters;
  m_Prepared = false;
}

void
UltrasoundSimulationKernel::SetMask(const std::vector<unsigned char> * mask)
{
  m_UserMask = mask;
  m_Prepared = false;
}

void
UltrasoundSimulationKernel::SetMultiThreader(MultiThreaderBase * threader)
{
  m_Threader = threader;
}

bool
UltrasoundSimulationKernel::SIMDAvailable()
{
#ifdef SPINEREG_US_AVX2
  static const bool avx2 = __builtin_cpu_supports("avx2") != 0;
  return avx2;
#else
  return false;
#endif
}

void
UltrasoundSimulationKernel::Prepare()
{
  m_Prepared = false;
  if (!m_CT)
  {
    itkGenericExceptionMacro(<< "ultrasound simulation: no CT set");
  }
  const auto ctSize = m_CT->GetBufferedRegion().GetSize();
  for (unsigned d = 0; d < 3; ++d)
  {
    if (ctSize[d] < 2)
    {
      itkGenericExceptionMacro(<< "ultrasound simulation: the CT must have at least 2 voxels along every axis; size is "
                               << ctSize);
    }
    if (m_Size[d] < 1)
    {
      itkGenericExceptionMacro(<< "ultrasound simulation: the ultrasound grid is empty (size " << m_Size << ")");
    }
    if (!(m_Spacing[d] > 0.0) || !std::isfinite(m_Spacing[d]) || !(m_CT->GetSpacing()[d] > 0.0))
    {
      itkGenericExceptionMacro(<< "ultrasound simulation: non-positive spacing");
    }
  }
  m_Probe.Validate();
  if (!(m_Parameters.BoneGradientThreshold > 0.0) || !(m_Parameters.LogCompression > 0.0))
  {
    itkGenericExceptionMacro(<< "ultrasound simulation: tau and the log-compression constant must be positive");
  }
  IndexToPhysicalMatrix(m_Direction, m_Spacing, m_IndexToPhysical);
  if (!Mat3Inverse(m_IndexToPhysical, m_PhysicalToIndex))
  {
    itkGenericExceptionMacro(<< "ultrasound simulation: the ultrasound grid's direction matrix is singular");
  }
  double ctm[9], ctinv[9];
  IndexToPhysicalMatrix(m_CT->GetDirection(), m_CT->GetSpacing(), ctm);
  if (!Mat3Inverse(ctm, ctinv))
  {
    itkGenericExceptionMacro(<< "ultrasound simulation: the CT's direction matrix is singular");
  }
  for (int i = 0; i < 3; ++i)
  {
    for (int j = 0; j < 3; ++j)
    {
      m_GradientMatrix[3 * i + j] = m_PhysicalToIndex[3 * j + i];
    }
  }

  const long n0 = m_Size[0], n1 = m_Size[1], n2 = m_Size[2];
  m_NumberOfVoxels = static_cast<SizeValueType>(n0) * n1 * n2;
  if (m_UserMask && m_UserMask->size() != m_NumberOfVoxels)
  {
    itkGenericExceptionMacro(<< "ultrasound simulation: the mask has " << m_UserMask->size() << " voxels, the grid "
                             << m_NumberOfVoxels);
  }
  m_Mask.assign(m_NumberOfVoxels, 1);
  m_NumberOfMaskVoxels = 0;
  const bool fan = m_Probe.Type == UltrasoundProbeGeometry::ProbeType::Curvilinear;
  for (long i2 = 0; i2 < n2; ++i2)
  {
    for (long i1 = 0; i1 < n1; ++i1)
    {
      for (long i0 = 0; i0 < n0; ++i0)
      {
        const SizeValueType v = i0 + n0 * (i1 + n1 * i2);
        bool                in = !m_UserMask || (*m_UserMask)[v] != 0;
        if (in && fan)
        {
          Point<double, 3> x;
          for (int r = 0; r < 3; ++r)
          {
            x[r] = m_Origin[r] + m_IndexToPhysical[3 * r] * i0 + m_IndexToPhysical[3 * r + 1] * i1 +
                   m_IndexToPhysical[3 * r + 2] * i2;
          }
          in = m_Probe.IsInsideFieldOfView(x);
        }
        m_Mask[v] = in ? 1 : 0;
        m_NumberOfMaskVoxels += in ? 1 : 0;
      }
    }
  }
  if (m_NumberOfMaskVoxels == 0)
  {
    itkGenericExceptionMacro(<< "ultrasound simulation: the mask / field of view selects no voxel of the grid");
  }

  // Sweep axis: the grid axis along which the beam advances fastest (index units).
  Vector<double, 3> d = fan ? m_Probe.Axis : m_Probe.BeamDirection;
  d /= Norm(d);
  double dI[3];
  Mat3Vec(m_PhysicalToIndex, d.GetDataPointer(), dI);
  m_SweepAxis = 0;
  for (unsigned j = 1; j < 3; ++j)
  {
    if (std::abs(dI[j]) > std::abs(dI[m_SweepAxis]))
    {
      m_SweepAxis = j;
    }
  }
  m_SweepSign = dI[m_SweepAxis] >= 0.0 ? 1 : -1;

  // Needed range of every grid row: mask voxels dilated by one (6-neighbourhood).
  const long        rows = n1 * n2;
  std::vector<long> first(rows, n0), last(rows, -1);
  for (long r = 0; r < rows; ++r)
  {
    const unsigned char * m = m_Mask.data() + r * n0;
    for (long i0 = 0; i0 < n0; ++i0)
    {
      if (m[i0])
      {
        first[r] = std::min(first[r], i0);
        last[r] = i0;
      }
    }
  }
  m_RowLo.assign(rows, 0);
  m_RowHi.assign(rows, 0);
  for (long i2 = 0; i2 < n2; ++i2)
  {
    for (long i1 = 0; i1 < n1; ++i1)
    {
      long lo = n0, hi = -1;
      for (long e2 = -1; e2 <= 1; ++e2)
      {
        for (long e1 = -1; e1 <= 1; ++e1)
        {
          if (e1 != 0 && e2 != 0)
          {
            continue;
          }
          const long j1 = i1 + e1, j2 = i2 + e2;
          if (j1 < 0 || j1 >= n1 || j2 < 0 || j2 >= n2)
          {
            continue;
          }
          const long r = j1 + n1 * j2;
          if (last[r] < 0)
          {
            continue;
          }
          const long margin = (e1 == 0 && e2 == 0) ? 1 : 0;
          lo = std::min(lo, first[r] - margin);
          hi = std::max(hi, last[r] + margin);
        }
      }
      const long r = i1 + n1 * i2;
      m_RowLo[r] = static_cast<int>(std::max(0L, lo));
      m_RowHi[r] = static_cast<int>(std::min(n0, hi + 1));
      if (hi < 0)
      {
        m_RowLo[r] = m_RowHi[r] = 0;
      }
    }
  }

  m_HU.assign(m_NumberOfVoxels, 0.0f);
  m_Overlap.assign(m_NumberOfVoxels, 0);
  const unsigned      k = m_SweepAxis;
  const unsigned      a = (k == 0) ? 1 : 0;
  const unsigned      b = (k == 2) ? 1 : 2;
  const SizeValueType sliceSize = static_cast<SizeValueType>(m_Size[a]) * m_Size[b];
  m_IPrev.assign(sliceSize, 1.0f);
  m_ICur.assign(sliceSize, 1.0f);
  m_OPrev.assign(sliceSize, 0.0f);
  m_OCur.assign(sliceSize, 0.0f);
  m_RowMoments.assign(m_Size[b], LC2Moments());

  // The march's precomputed mask handling: per voxel whether it and its six
  // neighbours all lie in the grid and in the mask (then the gradient is a plain
  // central difference, no per-neighbour mask test), and per marched row (slice
  // ks, row jb along axis a) the span [lo, hi) of its mask voxels (outside it
  // the beam is just reset, no per-voxel work).
  {
    const long ns[3] = { n0, n1, n2 };
    const long st[3] = { 1, n0, n0 * n1 };
    m_Interior.assign(m_NumberOfVoxels, 0);
    for (long i2 = 1; i2 + 1 < n2; ++i2)
    {
      for (long i1 = 1; i1 + 1 < n1; ++i1)
      {
        const SizeValueType   r = static_cast<SizeValueType>(n0) * (i1 + n1 * i2);
        const unsigned char * m = m_Mask.data() + r;
        unsigned char *       in = m_Interior.data() + r;
        for (long i0 = 1; i0 + 1 < n0; ++i0)
        {
          in[i0] = (m[i0] && m[i0 - 1] && m[i0 + 1] && m[i0 - st[1]] && m[i0 + st[1]] && m[i0 - st[2]] && m[i0 + st[2]])
                     ? 1
                     : 0;
        }
      }
    }
    const long na = ns[a], nb = ns[b], nk = ns[k];
    m_SpanLo.assign(static_cast<SizeValueType>(nk) * nb, 0);
    m_SpanHi.assign(static_cast<SizeValueType>(nk) * nb, 0);
    for (long jb = 0; jb < nb; ++jb)
    {
      for (long ks = 0; ks < nk; ++ks)
      {
        const unsigned char * m = m_Mask.data() + jb * st[b] + ks * st[k];
        long                  lo = na, hi = 0;
        for (long ja = 0; ja < na; ++ja)
        {
          if (m[ja * st[a]])
          {
            lo = std::min(lo, ja);
            hi = ja + 1;
          }
        }
        m_SpanLo[ks + nk * jb] = static_cast<int>(std::min(lo, hi));
        m_SpanHi[ks + nk * jb] = static_cast<int>(hi);
      }
    }
  }
  if (!m_Threader)
  {
    m_Threader = MultiThreaderBase::New();
  }
  m_Prepared = true;
}

SizeValueType
UltrasoundSimulationKernel::SampleCT(const TransformType * transform)
{
  if (!m_Prepared)
  {
    Prepare();
  }
  if (!transform)
  {
    itkGenericExceptionMacro(<< "ultrasound simulation: no transform set");
  }
  Resample(transform);
  // Only the sampled spans of the rows can hold mask voxels.
  SizeValueType       covered = 0;
  const SizeValueType rows = static_cast<SizeValueType>(m_Size[1]) * m_Size[2];
  for (SizeValueType r = 0; r < rows; ++r)
  {
    const SizeValueType base = r * m_Size[0];
    for (long i0 = m_RowLo[r]; i0 < m_RowHi[r]; ++i0)
    {
      covered += (m_Mask[base + i0] & m_Overlap[base + i0]) ? 1 : 0;
    }
  }
  return covered;
}

void
UltrasoundSimulationKernel::ComputeFieldOfViewTotals(const float * ultrasound,
                                                     double &      n,
                                                     double &      sumU,
                                                     double &      sumUU) const
{
  if (!m_Prepared || !ultrasound)
  {
    itkGenericExceptionMacro(<< "ultrasound simulation: ComputeFieldOfViewTotals needs Prepare() and the ultrasound");
  }
  n = sumU = sumUU = 0.0;
  for (SizeValueType v = 0; v < m_NumberOfVoxels; ++v)
  {
    if (m_Mask[v])
    {
      const double u = ultrasound[v];
      n += 1.0;
      sumU += u;
      sumUU += u * u;
    }
  }
}

void
UltrasoundSimulationKernel::Resample(const TransformType * transform)
{
  const long  n0 = m_Size[0], n1 = m_Size[1], n2 = m_Size[2];
  const auto  ctSize = m_CT->GetBufferedRegion().GetSize();
  const long  cn[3] = { static_cast<long>(ctSize[0]), static_cast<long>(ctSize[1]), static_cast<long>(ctSize[2]) };
  const long  cst[3] = { 1, cn[0], cn[0] * cn[1] };
  const float chi[3] = { float(cn[0] - 1), float(cn[1] - 1), float(cn[2] - 1) };
  const long  ccell[3] = { cn[0] - 2, cn[1] - 2, cn[2] - 2 };
  double      ctm[9], ctinv[9];
  IndexToPhysicalMatrix(m_CT->GetDirection(), m_CT->GetSpacing(), ctm);
  Mat3Inverse(ctm, ctinv);
  ImageBase<3>::PointType ctOrigin;
  m_CT->TransformIndexToPhysicalPoint(m_CT->GetBufferedRegion().GetIndex(), ctOrigin);
  const float *   ct = m_CT->GetBufferPointer();
  float *         hu = m_HU.data();
  unsigned char * ov = m_Overlap.data();

  using LinearType = MatrixOffsetTransformBase<double, 3, 3>;
  const auto * linear = dynamic_cast<const LinearType *>(transform);
  double       c0[3], cm[9];
  if (linear)
  {
    double A[9];
    for (int i = 0; i < 3; ++i)
    {
      for (int j = 0; j < 3; ++j)
      {
        A[3 * i + j] = linear->GetMatrix()(i, j);
      }
    }
    const auto off = linear->GetOffset();
    double     t[3], v[3];
    Mat3Vec(A, m_Origin.GetDataPointer(), t);
    for (int i = 0; i < 3; ++i)
    {
      v[i] = t[i] + off[i] - ctOrigin[i];
    }
    Mat3Vec(ctinv, v, c0);
    double tmp[9];
    Mat3Mul(A, m_IndexToPhysical, tmp);
    Mat3Mul(ctinv, tmp, cm);
  }
  const double * gm = m_IndexToPhysical;
  const auto     org = m_Origin;
  // The AVX2 rows index the CT with 32-bit offsets.
  const bool simd = m_UseSIMD && SIMDAvailable() && double(cn[0]) * cn[1] * cn[2] < 2147483647.0;
  m_Threader->ParallelizeArray(
    0,
    static_cast<SizeValueType>(n1 * n2),
    [&](SizeValueType r) {
      const long lo = m_RowLo[r], hi = m_RowHi[r];
      if (lo >= hi)
      {
        return;
      }
      const long i1 = static_cast<long>(r) % n1, i2 = static_cast<long>(r) / n1;
      const long base = static_cast<long>(r) * n0;
      if (linear)
      {
        // Row start in double, then the row in float (exact enough: |error| << 1e-3 voxel).
        // Everything the loop reads is a local (the byte stores to the
        // overlap flags could alias the captured variables and force reloads).
        const double    cs0 = c0[0] + cm[1] * i1 + cm[2] * i2;
        const double    cs1 = c0[1] + cm[4] * i1 + cm[5] * i2;
        const double    cs2 = c0[2] + cm[7] * i1 + cm[8] * i2;
        const double    dx = cm[0], dy = cm[3], dz = cm[6];
        const float     lhi[3] = { chi[0], chi[1], chi[2] };
        const long      lcell[3] = { ccell[0], ccell[1], ccell[2] };
        const long      lst[3] = { cst[0], cst[1], cst[2] };
        const float *   lct = ct;
        float *         lhu = hu + base;
        unsigned char * lov = ov + base;
        // Prefetch the CT cache lines of the next row's samples while this one
        // is sampled: on a coarse grid every sample is several CT voxels from
        // the last, in four CT rows, and the crop does not fit in the cache.
        if (static_cast<long>(r) + 1 < n1 * n2)
        {
          const long   nlo = m_RowLo[r + 1], nhi = m_RowHi[r + 1];
          const long   j1 = static_cast<long>(r + 1) % n1, j2 = static_cast<long>(r + 1) / n1;
          const double ns0 = c0[0] + cm[1] * j1 + cm[2] * j2;
          const double ns1 = c0[1] + cm[4] * j1 + cm[5] * j2;
          const double ns2 = c0[2] + cm[7] * j1 + cm[8] * j2;
          // Samples at most 12 floats apart along x: one (or more) in every 16-float cache line.
          const long every = std::max(1L, static_cast<long>(12.0 / std::max(1e-3, std::abs(dx))));
          for (long i0 = nlo; i0 < nhi; i0 += every)
          {
            const long x = static_cast<long>(ns0 + dx * i0), y = static_cast<long>(ns1 + dy * i0),
                       z = static_cast<long>(ns2 + dz * i0);
            if (x >= 0 && y >= 0 && z >= 0 && x <= lcell[0] && y <= lcell[1] && z <= lcell[2])
            {
              const float * q = lct + x + y * lst[1] + z * lst[2];
              PrefetchCell(q, lst[1], lst[2]);
            }
          }
        }
#ifdef SPINEREG_US_AVX2
        if (simd)
        {
          ResampleRowArgs args{ lct, lst[1], lst[2], lhi, lcell, lst, { cs0, cs1, cs2 }, { dx, dy, dz }, lhu, lov };
          ResampleRowAVX2(args, lo, hi);
          return;
        }
#endif
        for (long i0 = lo; i0 < hi; ++i0)
        {
          bool        inside;
          const float x = static_cast<float>(cs0 + dx * i0);
          const float y = static_cast<float>(cs1 + dy * i0);
          const float z = static_cast<float>(cs2 + dz * i0);
          lhu[i0] = SampleTrilinear(lct, lhi, lcell, lst, x, y, z, inside);
          lov[i0] = inside ? 1 : 0;
        }
      }
      else
      {
        for (long i0 = lo; i0 < hi; ++i0)
        {
          TransformType::InputPointType x;
          for (int i = 0; i < 3; ++i)
          {
            x[i] = org[i] + gm[3 * i] * i0 + gm[3 * i + 1] * i1 + gm[3 * i + 2] * i2;
          }
          const auto y = transform->TransformPoint(x);
          double     v[3] = { y[0] - ctOrigin[0], y[1] - ctOrigin[1], y[2] - ctOrigin[2] };
          double     c[3];
          Mat3Vec(ctinv, v, c);
          bool inside;
          hu[base + i0] = SampleTrilinear(
            ct, chi, ccell, cst, static_cast<float>(c[0]), static_cast<float>(c[1]), static_cast<float>(c[2]), inside);
          ov[base + i0] = inside ? 1 : 0;
        }
      }
    },
    nullptr);
}

void
UltrasoundSimulationKernel::Run(const TransformType * transform,
                                float *               reflection,
                                float *               mapped,
                                unsigned char *       label,
                                const float *         ultrasound,
                                LC2Moments *          moments)
{
  if (!m_Prepared)
  {
    Prepare();
  }
  if (!transform)
  {
    itkGenericExceptionMacro(<< "ultrasound simulation: no transform set");
  }
  Resample(transform);
  March(m_HU.data(), m_Overlap.data(), reflection, mapped, label, ultrasound, moments);
}

void
UltrasoundSimulationKernel::RunOnSampledCT(const float *         huOnGrid,
                                           const unsigned char * overlapOnGrid,
                                           float *               reflection,
                                           float *               mapped,
                                           unsigned char *       label,
                                           const float *         ultrasound,
                                           LC2Moments *          moments)
{
  if (!m_Prepared)
  {
    Prepare();
  }
  if (!huOnGrid || !overlapOnGrid)
  {
    itkGenericExceptionMacro(<< "ultrasound simulation: RunOnSampledCT needs the sampled CT and its overlap flags");
  }
  March(huOnGrid, overlapOnGrid, reflection, mapped, label, ultrasound, moments);
}

void
UltrasoundSimulationKernel::GetRowRange(SizeValueType row, int & lo, int & hi) const
{
  if (!m_Prepared || row >= m_RowLo.size())
  {
    itkGenericExceptionMacro(<< "ultrasound simulation: GetRowRange needs Prepare() and a row below "
                             << m_RowLo.size());
  }
  lo = m_RowLo[row];
  hi = m_RowHi[row];
}

void
UltrasoundSimulationKernel::March(const float *         hu,
                                  const unsigned char * ov,
                                  float *               reflection,
                                  float *               mapped,
                                  unsigned char *       label,
                                  const float *         ultrasound,
                                  LC2Moments *          moments)
{

  const long     n[3] = { static_cast<long>(m_Size[0]), static_cast<long>(m_Size[1]), static_cast<long>(m_Size[2]) };
  const long     st[3] = { 1, n[0], n[0] * n[1] };
  const unsigned k = m_SweepAxis;
  const unsigned a = (k == 0) ? 1 : 0;
  const unsigned b = (k == 2) ? 1 : 2;
  const long     na = n[a], nb = n[b], nk = n[k];
  const bool     fan = m_Probe.Type == UltrasoundProbeGeometry::ProbeType::Curvilinear;

  Vector<double, 3> beam = m_Probe.BeamDirection;
  beam /= Norm(beam);
  double dIlin[3];
  Mat3Vec(m_PhysicalToIndex, beam.GetDataPointer(), dIlin);
  // Linear probe: the upstream point is a fixed lateral offset in the previous slice.
  const double linDa = -dIlin[a] / std::abs(dIlin[k]);
  const double linDb = -dIlin[b] / std::abs(dIlin[k]);

  const double          tau = m_Parameters.BoneGradientThreshold;
  const double          tau2 = tau * tau;
  const double          muOffset = m_Parameters.MuOffset;
  const float           logA = static_cast<float>(m_Parameters.LogCompression);
  const float           logNorm = 1.0f / std::log1p(logA);
  const float           pScale = static_cast<float>(m_Parameters.MappedCTScale);
  const float           pOffset = static_cast<float>(m_Parameters.MappedCTOffset);
  const double *        G = m_GradientMatrix;
  const double *        M = m_IndexToPhysical;
  const double *        Minv = m_PhysicalToIndex;
  const auto            org = m_Origin;
  const auto            apex = m_Probe.Apex;
  const unsigned char * mask = m_Mask.data();
  const unsigned char * interior = m_Interior.data();
  const bool            wantMoments = ultrasound && moments;
  const bool            simdMarch = m_UseSIMD && SIMDAvailable();
  const long            sweepSign = m_SweepSign;
  if (wantMoments)
  {
    std::fill(m_RowMoments.begin(), m_RowMoments.end(), LC2Moments());
  }

  // Float constants of the hot loop.
  const float Gf[9] = { float(G[0]), float(G[1]), float(G[2]), float(G[3]), float(G[4]),
                        float(G[5]), float(G[6]), float(G[7]), float(G[8]) };
  const bool  diagonalG =
    Gf[1] == 0.0f && Gf[2] == 0.0f && Gf[3] == 0.0f && Gf[5] == 0.0f && Gf[6] == 0.0f && Gf[7] == 0.0f;
  const float tau2f = static_cast<float>(tau2);
  const float muOff = static_cast<float>(muOffset);
  // Upstream weights of a linear probe (constant lateral offset in the previous slice).
  const double linFa = std::floor(linDa), linFb = std::floor(linDb);
  const long   linA0 = static_cast<long>(linFa), linB0 = static_cast<long>(linFb);
  const float  linWa = static_cast<float>(linDa - linFa), linWb = static_cast<float>(linDb - linFb);

  // One row (fixed jb) of slice ks: upstream values from Iprev/Oprev, results to Icur/Ocur
  // (the same arrays for scan lines along a grid axis, which are independent).
  // `aligned`: the upstream voxel is the same (ja, jb) of the previous slice.
  // Compile-time sweep axis K, `Aligned`, `Fan` and `Outputs` (any output
  // image requested): the voxel loop indexes fixed axes and keeps its values
  // in registers.
  auto processRow = [&](auto             K,
                        auto             Aligned,
                        auto             Fan,
                        auto             Outputs,
                        long             ks,
                        bool             firstSlice,
                        long             jb,
                        const float *    Iprev,
                        const float *    Oprev,
                        float *          Icur,
                        float *          Ocur,
                        LC2Moments &     localOut,
                        LC2MomentLanes & lanes) {
    // Locals for everything the voxel loop reads: captured by reference, the
    // values would be reloaded after every store through a float or byte
    // pointer (which may alias them); the moments too stay in registers.
    LC2Moments            local = localOut;
    constexpr unsigned    rk = decltype(K)::value;
    constexpr unsigned    ra = (rk == 0) ? 1 : 0;
    constexpr unsigned    rb = (rk == 2) ? 1 : 2;
    constexpr bool        aligned = decltype(Aligned)::value;
    constexpr bool        outputs = decltype(Outputs)::value;
    const long            lSt[3] = { st[0], st[1], st[2] };
    const long            lNa = na, lNb = nb, lNk = nk;
    constexpr bool        lFan = decltype(Fan)::value;
    const float           lGf[9] = { Gf[0], Gf[1], Gf[2], Gf[3], Gf[4], Gf[5], Gf[6], Gf[7], Gf[8] };
    const float           lTau2 = tau2f, lMuOff = muOff, lLogA = logA, lLogNorm = logNorm;
    const float           lPScale = pScale, lPOffset = pOffset;
    const float *         lHu = hu;
    const unsigned char * lOv = ov;
    const unsigned char * lMask = mask;
    const unsigned char * lInterior = interior;
    float *               lReflection = outputs ? reflection : nullptr;
    float *               lMapped = outputs ? mapped : nullptr;
    unsigned char *       lLabel = outputs ? label : nullptr;
    const float *         lUltrasound = ultrasound;
    const bool            lWantMoments = wantMoments;
    const long            lLinA0 = linA0, lLinB0 = linB0;
    const float           lLinWa = linWa, lLinWb = linWb;
    const bool            lDiagonalG = diagonalG;
    const float lBeam[3] = { static_cast<float>(beam[0]), static_cast<float>(beam[1]), static_cast<float>(beam[2]) };
    // Bilinear upstream sample at lateral position (a0 + wa, b0 + wb); outside the grid = fresh beam.
    auto upstream = [&](long a0, float wa, long b0, float wb, float & I, float & O) {
      float sI = 0.0f, sO = 0.0f;
      for (int eb = 0; eb < 2; ++eb)
      {
        const float w_b = eb ? wb : 1.0f - wb;
        if (w_b == 0.0f)
          continue;
        const long bb = b0 + eb;
        for (int ea = 0; ea < 2; ++ea)
        {
          const float w = w_b * (ea ? wa : 1.0f - wa);
          if (w == 0.0f)
            continue;
          const long aa = a0 + ea;
          if (aa < 0 || aa >= lNa || bb < 0 || bb >= lNb)
          {
            sI += w;
          }
          else
          {
            sI += w * Iprev[aa + lNa * bb];
            sO += w * Oprev[aa + lNa * bb];
          }
        }
      }
      I = sI;
      O = sO;
    };
    long idx[3];
    idx[rk] = ks;
    idx[rb] = jb;
    idx[ra] = 0;
    const long base = idx[0] + lSt[1] * idx[1] + lSt[2] * idx[2];
    const long sa = lSt[ra];
    // Neighbours along k and b that exist in the grid (whether they are in the mask is checked per voxel).
    const long kMinus0 = ks > 0 ? lSt[rk] : 0, kPlus0 = ks < lNk - 1 ? lSt[rk] : 0;
    const long bMinus0 = jb > 0 ? lSt[rb] : 0, bPlus0 = jb < lNb - 1 ? lSt[rb] : 0;
    // Outside the mask: a fresh beam, empty outputs.
    auto outside = [&](long ja0, long ja1) {
      std::fill(Icur + ja0 + lNa * jb, Icur + ja1 + lNa * jb, 1.0f);
      std::fill(Ocur + ja0 + lNa * jb, Ocur + ja1 + lNa * jb, 0.0f);
      for (long ja = ja0; ja < ja1 && (lReflection || lMapped || lLabel); ++ja)
      {
        const long v = base + ja * sa;
        if (lReflection)
          lReflection[v] = 0.0f;
        if (lMapped)
          lMapped[v] = 0.0f;
        if (lLabel)
          lLabel[v] = UltrasoundOutside;
      }
    };
    const long spanLo = m_SpanLo[ks + lNk * jb], spanHi = m_SpanHi[ks + lNk * jb];
    if constexpr (ra == 0)
    {
      // The rows one work item marches lie a slice (along the beam) or a row
      // (oblique: rows of one slice) apart, too far for the hardware
      // prefetcher: prefetch what the next row reads and this one did not.
      const long nextK = ks + (aligned ? sweepSign : 0), nextB = jb + (aligned ? 0 : 1);
      if (nextK >= 0 && nextK < lNk && nextB < lNb)
      {
        const long next = aligned ? sweepSign * lSt[rk] : lSt[rb];
        // Only addresses inside the grid's buffers (a pointer past them would
        // be undefined behaviour even though a prefetch never faults).
        const long nv = static_cast<long>(m_NumberOfVoxels);
        auto       fetch = [nv](const auto * buffer, long i) {
          if (i >= 0 && i < nv)
          {
            __builtin_prefetch(buffer + i);
          }
        };
        for (long ja = spanLo; ja < spanHi; ja += 16)
        {
          const long v = base + ja + next;
          fetch(lHu, v + next);
          if (!aligned)
          {
            fetch(lHu, v + lSt[rk]);
            fetch(lHu, v - lSt[rk]);
          }
          if (lWantMoments)
          {
            fetch(lUltrasound, v);
          }
          if (((ja - spanLo) & 63) == 0)
          {
            fetch(lOv, v);
            fetch(lInterior, v);
            fetch(lMask, v);
          }
        }
      }
    }
    outside(0, spanLo);
    outside(spanHi, lNa);
    // One voxel of the row (the scalar code; the AVX2 blocks below do the same).
    auto voxel = [&](long ja) {
      const long v = base + ja * sa;
      const long li = ja + lNa * jb;
      if (!lMask[v])
      {
        outside(ja, ja + 1);
        return;
      }
      // Beam direction here (physical) and the beam arriving from upstream.
      float d0, d1, d2, Iup = 1.0f, Oup = 0.0f;
      if (firstSlice)
      {
        Iup = 1.0f;
        Oup = 0.0f;
      }
      else if (aligned)
      {
        Iup = Iprev[li];
        Oup = Oprev[li];
      }
      if (lFan)
      {
        idx[ra] = ja;
        double x[3], dphys[3];
        for (int r = 0; r < 3; ++r)
        {
          x[r] = org[r] + M[3 * r] * idx[0] + M[3 * r + 1] * idx[1] + M[3 * r + 2] * idx[2] - apex[r];
        }
        const double len = std::sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2]);
        const double il = len > 0.0 ? 1.0 / len : 0.0;
        for (int r = 0; r < 3; ++r)
        {
          dphys[r] = x[r] * il;
        }
        d0 = static_cast<float>(dphys[0]);
        d1 = static_cast<float>(dphys[1]);
        d2 = static_cast<float>(dphys[2]);
        if (!firstSlice)
        {
          double dI[3];
          Mat3Vec(Minv, dphys, dI);
          const double dk = dI[rk] * m_SweepSign;
          if (dk > 1e-6)
          {
            const double ua = ja - dI[ra] / dk, ub = jb - dI[rb] / dk;
            const double fa = std::floor(ua), fb = std::floor(ub);
            upstream(static_cast<long>(fa),
                     static_cast<float>(ua - fa),
                     static_cast<long>(fb),
                     static_cast<float>(ub - fb),
                     Iup,
                     Oup);
          }
          else
          {
            Iup = 1.0f; // the beam does not advance through this slice: treat as fresh
            Oup = 0.0f;
          }
        }
      }
      else
      {
        d0 = lBeam[0];
        d1 = lBeam[1];
        d2 = lBeam[2];
        if (!firstSlice && !aligned)
        {
          upstream(ja + lLinA0, lLinWa, jb + lLinB0, lLinWb, Iup, Oup);
        }
      }

      const float   huv = lHu[v];
      float         R = 0.0f, I = 0.0f, O = 0.0f;
      unsigned char cls;
      if (Oup >= 0.5f || !(Iup > 1e-6f))
      {
        // Occluded: nothing of the gradient is needed.
        cls = UltrasoundOccluded;
        O = 1.0f;
      }
      else
      {
        // Index-space gradient: central differences over neighbours inside the field of
        // view (mask), one-sided where a neighbour is outside it or outside the grid, so
        // that what lies outside the field of view (air above the skin, say) never makes
        // an interface.
        auto diff = [&](long minus, long plus) {
          minus = (minus && lMask[v - minus]) ? minus : 0;
          plus = (plus && lMask[v + plus]) ? plus : 0;
          const float scale = (minus && plus) ? 0.5f : ((minus || plus) ? 1.0f : 0.0f);
          return (lHu[v + plus] - lHu[v - minus]) * scale;
        };
        float gI[3];
        if (lInterior[v])
        {
          // All six neighbours in the grid and the mask: plain central differences.
          gI[ra] = (lHu[v + sa] - lHu[v - sa]) * 0.5f;
          gI[rb] = (lHu[v + lSt[rb]] - lHu[v - lSt[rb]]) * 0.5f;
          gI[rk] = (lHu[v + lSt[rk]] - lHu[v - lSt[rk]]) * 0.5f;
        }
        else
        {
          gI[ra] = diff(ja > 0 ? sa : 0, ja < lNa - 1 ? sa : 0);
          gI[rb] = diff(bMinus0, bPlus0);
          gI[rk] = diff(kMinus0, kPlus0);
        }
        // Physical gradient (a diagonal matrix, an axis-aligned grid, skips the zero terms: same values).
        const float g0 = lDiagonalG ? lGf[0] * gI[0] : lGf[0] * gI[0] + lGf[1] * gI[1] + lGf[2] * gI[2];
        const float g1 = lDiagonalG ? lGf[4] * gI[1] : lGf[3] * gI[0] + lGf[4] * gI[1] + lGf[5] * gI[2];
        const float g2c = lDiagonalG ? lGf[8] * gI[2] : lGf[6] * gI[0] + lGf[7] * gI[1] + lGf[8] * gI[2];
        const float g2 = g0 * g0 + g1 * g1 + g2c * g2c;
        const float mu = std::max(1.0f, huv + lMuOff);
        // Where along the scan line a steep edge is a bone interface: on its bone
        // side, i.e. where the second difference along the line is <= 0 (at or
        // past the edge's midpoint). Central differences exceed tau one voxel
        // before a step already (in the soft tissue); the bright surface of a
        // real (and of the phantom's) ultrasound lies at the bone's first voxel.
        // A voxel that would transmit nothing ((|g| / 2 mu)^2 >= 1) reflects
        // fully wherever it lies.
        auto onBoneSide = [&]() {
          const long  up = (kMinus0 && lMask[v - kMinus0]) ? kMinus0 : 0;
          const long  down = (kPlus0 && lMask[v + kPlus0]) ? kPlus0 : 0;
          const float h0 = lHu[v - up], h1 = lHu[v + down];
          return h0 + h1 <= 2.0f * huv;
        };
        if (g2 >= lTau2 && (g2 * 0.25f >= mu * mu || onBoneSide()))
        {
          cls = UltrasoundBoneInterface;
          R = Iup;
          O = 1.0f;
        }
        else
        {
          cls = UltrasoundNormal;
          const float inv4mu2 = 0.25f / (mu * mu);
          const float q = g2 * inv4mu2; // (|g| / 2 mu)^2
          const float dg = d0 * g0 + d1 * g1 + d2 * g2c;
          if (dg > 0.0f)
          {
            R = Iup * std::min(1.0f, dg * std::sqrt(g2) * inv4mu2);
          }
          I = Iup * std::min(1.0f, std::max(0.0f, 1.0f - q));
        }
      }
      Icur[li] = I;
      Ocur[li] = O;
      // log(1 + a R) / log(1 + a): a short series where a R is small (|error| < 3e-9).
      const float x = lLogA * R;
      const float Rl = (x < 0.01f ? x * (1.0f - x * (0.5f - x * (1.0f / 3.0f))) : std::log1p(x)) * lLogNorm;
      const float p = lPScale * huv + lPOffset;
      const bool  overlap = lOv[v] != 0;
      if (lReflection)
        lReflection[v] = Rl;
      if (lMapped)
        lMapped[v] = p;
      if (lLabel)
        lLabel[v] = overlap ? cls : static_cast<unsigned char>(UltrasoundOutside);
      if (lWantMoments && overlap)
      {
        const double u = lUltrasound[v];
        if (cls == UltrasoundNormal)
          local.AddFit(p, Rl, u);
        else if (cls == UltrasoundOccluded)
          local.AddOccluded(u);
        else
          local.AddBone(u);
      }
    };
#ifdef SPINEREG_US_AVX2
    if constexpr (ra == 0 && !lFan)
    {
      // The oblique beam's upstream rows (scalar rows where a needed one is
      // outside the grid).
      const long b0 = jb + lLinB0, b1 = lLinWb != 0.0f ? b0 + 1 : b0;
      if (simdMarch && (aligned || firstSlice || (b0 >= 0 && b1 < lNb)))
      {
        // Blocks of 8 interior voxels in AVX2; the scalar voxel for the voxels
        // at the mask's edge or the grid's.
        MarchRowArgs args;
        args.HU = lHu + base;
        args.Overlap = lOv + base;
        args.Interior = lInterior + base;
        args.Ultrasound = lWantMoments ? lUltrasound + base : nullptr;
        args.Reflection = lReflection ? lReflection + base : nullptr;
        args.Mapped = lMapped ? lMapped + base : nullptr;
        args.Label = lLabel ? lLabel + base : nullptr;
        args.IPrev = Iprev + lNa * jb;
        args.OPrev = Oprev + lNa * jb;
        args.ICur = Icur + lNa * jb;
        args.OCur = Ocur + lNa * jb;
        args.Stride1 = lSt[1];
        args.Stride2 = lSt[2];
        args.StrideK = lSt[rk];
        args.FirstSlice = firstSlice;
        args.DiagonalG = lDiagonalG;
        std::copy(lGf, lGf + 9, args.G);
        std::copy(lBeam, lBeam + 3, args.Beam);
        args.Tau2 = lTau2;
        args.MuOffset = lMuOff;
        args.LogA = lLogA;
        args.LogNorm = lLogNorm;
        args.PScale = lPScale;
        args.POffset = lPOffset;
        args.Aligned = aligned;
        args.VecLo = 0;
        args.VecHi = lNa;
        if (!aligned && !firstSlice)
        {
          // The weights as the scalar upstream() forms them.
          const float wb0 = 1.0f - lLinWb, wb1 = lLinWb, wa0 = 1.0f - lLinWa, wa1 = lLinWa;
          args.UpA = lLinA0;
          args.IUp0 = Iprev + lNa * b0;
          args.IUp1 = Iprev + lNa * b1;
          args.OUp0 = Oprev + lNa * b0;
          args.OUp1 = Oprev + lNa * b1;
          args.W00 = wb0 * wa0;
          args.W01 = wb0 * wa1;
          args.W10 = wb1 * wa0;
          args.W11 = wb1 * wa1;
          // ja + UpA and ja + UpA + 1 inside [0, na).
          args.VecLo = std::max(0L, -lLinA0);
          args.VecHi = lNa - 1 - lLinA0;
        }
        MarchRowAVX2(args, spanLo, spanHi, lanes, voxel);
        localOut = local;
        return;
      }
    }
#endif
    for (long ja = spanLo; ja < spanHi; ++ja)
    {
      voxel(ja);
    }
    localOut = local;
  };

  // processRow for the run-time sweep axis, probe and outputs.
  const bool anyOutput = reflection || mapped || label;
  auto       runRow = [&](auto             aligned,
                    long             ks,
                    bool             firstSlice,
                    long             jb,
                    const float *    Iprev,
                    const float *    Oprev,
                    float *          Icur,
                    float *          Ocur,
                    LC2Moments &     local,
                    LC2MomentLanes & lanes) {
    auto withAxis = [&](auto K) {
      auto withFan = [&](auto F) {
        if (anyOutput)
          processRow(K, aligned, F, std::true_type(), ks, firstSlice, jb, Iprev, Oprev, Icur, Ocur, local, lanes);
        else
          processRow(K, aligned, F, std::false_type(), ks, firstSlice, jb, Iprev, Oprev, Icur, Ocur, local, lanes);
      };
      if (fan)
        withFan(std::true_type());
      else
        withFan(std::false_type());
    };
    if (k == 0)
      withAxis(std::integral_constant<unsigned, 0>());
    else if (k == 1)
      withAxis(std::integral_constant<unsigned, 1>());
    else
      withAxis(std::integral_constant<unsigned, 2>());
  };

  const bool independentLines = !fan && std::abs(linDa) < 1e-12 && std::abs(linDb) < 1e-12;
  if (independentLines)
  {
    // Beam along a grid axis: every scan line on its own, one parallel pass.
    std::fill(m_ICur.begin(), m_ICur.end(), 1.0f);
    std::fill(m_OCur.begin(), m_OCur.end(), 0.0f);
    float * I = m_ICur.data();
    float * O = m_OCur.data();
    m_Threader->ParallelizeArray(
      0,
      static_cast<SizeValueType>(nb),
      [&](SizeValueType jbu) {
        const long     jb = static_cast<long>(jbu);
        LC2Moments     local;
        LC2MomentLanes lanes;
        for (long s = 0; s < nk; ++s)
        {
          const long ks = m_SweepSign > 0 ? s : nk - 1 - s;
          runRow(std::true_type(), ks, s == 0, jb, I, O, I, O, local, lanes);
        }
        if (wantMoments)
        {
          lanes.AddTo(local);
          m_RowMoments[jb] += local;
        }
      },
      nullptr);
  }
  else
  {
    // Oblique beam or fan: slice by slice, rows of a slice in parallel.
    for (long s = 0; s < nk; ++s)
    {
      const long    ks = m_SweepSign > 0 ? s : nk - 1 - s;
      const float * Iprev = m_IPrev.data();
      const float * Oprev = m_OPrev.data();
      float *       Icur = m_ICur.data();
      float *       Ocur = m_OCur.data();
      m_Threader->ParallelizeArray(
        0,
        static_cast<SizeValueType>(nb),
        [&](SizeValueType jbu) {
          const long     jb = static_cast<long>(jbu);
          LC2Moments     local;
          LC2MomentLanes lanes;
          runRow(std::false_type(), ks, s == 0, jb, Iprev, Oprev, Icur, Ocur, local, lanes);
          if (wantMoments)
          {
            lanes.AddTo(local);
            m_RowMoments[jb] += local;
          }
        },
        nullptr);
      std::swap(m_IPrev, m_ICur);
      std::swap(m_OPrev, m_OCur);
    }
  }
  if (wantMoments)
  {
    LC2Moments total;
    for (const auto & m : m_RowMoments)
    {
      total += m;
    }
    *moments = total;
  }
}

} // namespace spinereg
} // namespace itk
