/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkUltrasoundSimulationKernelInternal.h"

#include "itkSpineRegNumerics.h"

#include <cstring>

#ifdef SPINEREG_US_AVX2
#  include <immintrin.h>

#  define SPINEREG_AVX2_INLINE __attribute__((target("avx2"), always_inline)) inline
// AVX2 paths (target attribute + run-time check; the default build has no
// -march flags). No FMA is enabled in them, so every sum and product rounds as
// in the scalar code: the same values bit for bit.

namespace itk
{
namespace spinereg
{
namespace ultrasound_kernel
{
namespace
{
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

} // namespace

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

namespace
{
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
} // namespace

__attribute__((target("avx2"))) void
MarchInteriorRunAVX2(const MarchRowArgs & a, long ja, long end, LC2MomentLanes & acc)
{
  for (; ja + 8 <= end; ja += 8)
  {
    MarchBlockAVX2<false>(a, ja, 8, acc);
  }
  if (ja < end)
  {
    MarchBlockAVX2<true>(a, ja, static_cast<int>(end - ja), acc);
  }
}
} // namespace ultrasound_kernel
} // namespace spinereg
} // namespace itk
#endif
