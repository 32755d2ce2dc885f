/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkDRRSlabWalk_h
#define itkDRRSlabWalk_h

// Siddon's exact radiological path walked slab by slab along the axis the
// rays mostly run along (an implementation header of DRRImageFilter, included
// by itkDRRRayTraversal.h), with its empty-block skipping at the ray's ends.

#include "itkIntTypes.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <vector>
#if defined(__SSE2__)
#  include <emmintrin.h>
#endif

namespace itk
{
namespace DRRImageFilterDetail
{
/** What the Siddon walks read of the attenuation cache: the values (padded
 * grid n, strides), the B^3 block flags (block grid), and for the slab walk
 * its axis f (stride 1) and the block columns' non-empty ranges along it
 * (BlockColumnRanges of dilated flags; nullptr: no skipping). */
template <typename TCacheValue>
struct SiddonVolume
{
  const TCacheValue *     mu;
  const SizeValueType *   n;
  const OffsetValueType * stride;
  const unsigned char *   nonEmpty;
  const SizeValueType *   grid;
  unsigned                B;
  unsigned                f;
  const std::int32_t *    columns;
};


/** A ray's walk in voxel cells (cell k covers [k, k + 1) along each axis of
 * the padded grid n): per axis the step (+1, -1 or 0), 1 / d and v0 / d (the
 * crossing time of boundary b is b inv - offset), the last cell, and the cell
 * at la (on a boundary going down, the cell below; clamped into the grid). */
struct RayStart
{
  OffsetValueType step[3], cell[3], hi[3];
  double          inv[3], offset[3];

  RayStart(const double v0[3], const double d[3], double la, const SizeValueType n[3])
  {
    for (unsigned a = 0; a < 3; ++a)
    {
      step[a] = d[a] > 0.0 ? 1 : (d[a] < 0.0 ? -1 : 0);
      inv[a] = step[a] != 0 ? 1.0 / d[a] : 0.0;
      offset[a] = v0[a] * inv[a];
      hi[a] = static_cast<OffsetValueType>(n[a]) - 1;
      const double w = v0[a] + la * d[a];
      const double fl = std::floor(w);
      cell[a] = static_cast<OffsetValueType>(fl);
      if (step[a] < 0 && fl == w)
      {
        --cell[a]; // exactly on a boundary going down: the cell below
      }
      cell[a] = std::min(std::max<OffsetValueType>(cell[a], 0), hi[a]);
    }
  }

  /** After a jump to time te across a face of axis e: along each other axis,
   * the cell after the crossings the walk makes before te (at te those of a
   * lower axis), searched forward from a little before the position at te
   * (the walk never goes back). False if one leaves the grid. */
  bool
  PlaceAt(const double v0[3], const double d[3], double te, unsigned e)
  {
    for (unsigned a = 0; a < 3; ++a)
    {
      if (a == e || step[a] == 0)
      {
        continue;
      }
      OffsetValueType c = static_cast<OffsetValueType>(std::floor(v0[a] + te * d[a])) - 2 * step[a];
      c = step[a] > 0 ? std::max(c, cell[a]) : std::min(c, cell[a]);
      for (;;)
      {
        const double t = static_cast<double>(step[a] > 0 ? c + 1 : c) * inv[a] - offset[a];
        if (!(t < te || (t == te && a < e)))
        {
          break;
        }
        c += step[a];
      }
      if (c < 0 || c > hi[a])
      {
        return false;
      }
      cell[a] = c;
    }
    return true;
  }
};

/** For each column of blocks along axis f (the blocks with the same indices
 * along the two other axes a1 < a2, column b1 + grid[a1] b2), the first and
 * the last non-empty block along f (grid[f] and -1 when none): what lets the
 * slab walk's block walks cross a column's empty ends in one step. */
inline void
BlockColumnRanges(const unsigned char *       nonEmpty,
                  const SizeValueType         grid[3],
                  unsigned                    f,
                  std::vector<std::int32_t> & ranges)
{
  const unsigned        a1 = f == 0 ? 1 : 0, a2 = f == 2 ? 1 : 2;
  const OffsetValueType blockStride[3] = { 1,
                                           static_cast<OffsetValueType>(grid[0]),
                                           static_cast<OffsetValueType>(grid[0] * grid[1]) };
  ranges.resize(2 * grid[a1] * grid[a2]);
  for (SizeValueType b2 = 0; b2 < grid[a2]; ++b2)
  {
    for (SizeValueType b1 = 0; b1 < grid[a1]; ++b1)
    {
      std::int32_t          lo = static_cast<std::int32_t>(grid[f]), hi = -1;
      const OffsetValueType base =
        static_cast<OffsetValueType>(b1) * blockStride[a1] + static_cast<OffsetValueType>(b2) * blockStride[a2];
      for (SizeValueType k = 0; k < grid[f]; ++k)
      {
        if (nonEmpty[base + static_cast<OffsetValueType>(k) * blockStride[f]])
        {
          lo = std::min(lo, static_cast<std::int32_t>(k));
          hi = static_cast<std::int32_t>(k);
        }
      }
      const SizeValueType c = b1 + grid[a1] * b2;
      ranges[2 * c] = lo;
      ranges[2 * c + 1] = hi;
    }
  }
}

/** Sums of runs of cache values (p, p + 1, ..., p + n - 1) along one ray.
 * The 16-bit values add up exactly as integers (so any grouping gives the
 * same sum), 16 at a time in SSE2 registers (part of x86-64), each run's
 * last 16 masked (read only where they lie before end): q - 32768 as signed
 * 16-bit, pairs added by pmaddwd into 32-bit lanes, 32768 a value added back
 * at the end (a lane gains at most 65536 a run: no overflow below 32768 runs
 * a ray). The float values are added one after another in double, in the
 * order of the walk, so that runs of zeros skipped or not change no bit. */
template <typename TCacheValue>
struct RunSums;

template <>
struct RunSums<std::uint16_t>
{
  std::uint64_t m_Scalar{ 0 };
  std::uint64_t m_Count{ 0 }; // the values added in SSE2 registers
#if defined(__SSE2__)
  __m128i m_Acc{ _mm_setzero_si128() };
#endif

  void
  Add(const std::uint16_t * p, OffsetValueType n, const std::uint16_t * end)
  {
    if (n <= 0)
    {
      return; // an empty run reads nothing (the masked loads below would read 16 values)
    }
#if defined(__SSE2__)
    if (end - p >= ((n + 15) & ~OffsetValueType{ 15 }))
    {
      const __m128i bias = _mm_set1_epi16(static_cast<short>(-32768));
      const __m128i ones = _mm_set1_epi16(1);
      m_Count += static_cast<std::uint64_t>(n);
      for (; n > 16; n -= 16, p += 16)
      {
        const __m128i lo = _mm_xor_si128(_mm_loadu_si128(reinterpret_cast<const __m128i *>(p)), bias);
        const __m128i hi = _mm_xor_si128(_mm_loadu_si128(reinterpret_cast<const __m128i *>(p + 8)), bias);
        m_Acc = _mm_add_epi32(m_Acc, _mm_add_epi32(_mm_madd_epi16(lo, ones), _mm_madd_epi16(hi, ones)));
      }
      const __m128i count = _mm_set1_epi16(static_cast<short>(n)); // 1 to 16 left

      const __m128i lo = _mm_and_si128(_mm_xor_si128(_mm_loadu_si128(reinterpret_cast<const __m128i *>(p)), bias),
                                       _mm_cmpgt_epi16(count, _mm_setr_epi16(0, 1, 2, 3, 4, 5, 6, 7)));
      const __m128i hi = _mm_and_si128(_mm_xor_si128(_mm_loadu_si128(reinterpret_cast<const __m128i *>(p + 8)), bias),
                                       _mm_cmpgt_epi16(count, _mm_setr_epi16(8, 9, 10, 11, 12, 13, 14, 15)));
      m_Acc = _mm_add_epi32(m_Acc, _mm_add_epi32(_mm_madd_epi16(lo, ones), _mm_madd_epi16(hi, ones)));
      return;
    }
#endif
    for (OffsetValueType k = 0; k < n; ++k)
    {
      m_Scalar += p[k];
    }
  }

  double
  Total() const
  {
    std::int64_t lanes = 0;
#if defined(__SSE2__)
    alignas(16) std::int32_t lane[4];
    _mm_store_si128(reinterpret_cast<__m128i *>(lane), m_Acc);
    lanes = static_cast<std::int64_t>(lane[0]) + lane[1] + lane[2] + lane[3];
#endif
    return static_cast<double>(static_cast<std::uint64_t>(lanes + 32768 * static_cast<std::int64_t>(m_Count)) +
                               m_Scalar);
  }
};

template <>
struct RunSums<float>
{
  double m_Sum{ 0.0 };

  void
  Add(const float * p, OffsetValueType n, const float *)
  {
    for (OffsetValueType k = 0; k < n; ++k)
    {
      m_Sum += static_cast<double>(p[k]);
    }
  }

  double
  Total() const
  {
    return m_Sum;
  }
};

/** Where the slab walk's empty ends lie: the first and the last block
 * along f (0 <= first, last < grid[f]; first > last when none) that the
 * segment sA < s < sB of a ray may find a non-zero value in. The ray is at
 * u[j] = uA[j] + (s - sA) slope[j] along the other axes a1 < a2, with
 * |slope[j]| <= 1 (f the dominant axis), so that across a block along f it
 * moves less than one block along each. The block flags must be dilated (a
 * 0: the block and its 26 neighbours hold only zeros, as DRRImageFilter
 * builds them), and their column ranges along f given (BlockColumnRanges):
 * from the block column the ray is in at a block's start, it stays within
 * one column of it until it has moved a whole block (at least that block
 * along f, or up to where it crosses that band's face, less a margin), and
 * every block of those columns before the column's first non-empty one
 * (after its last) holds only zeros, so the walk jumps over them whole. */
inline void
SlabWalkEmptyEnds(const SiddonVolume<void> & vol,
                  double                     sA,
                  double                     sB,
                  const double               uA[2],
                  const double               slope[2],
                  const double               inv[2],
                  OffsetValueType *          first,
                  OffsetValueType *          last)
{
  const unsigned        f = vol.f, axes[2] = { f == 0 ? 1u : 0u, f == 2 ? 1u : 2u };
  const OffsetValueType B = static_cast<OffsetValueType>(vol.B);
  const double          Bd = static_cast<double>(vol.B), invB = 1.0 / Bd;
  const OffsetValueType gridF = static_cast<OffsetValueType>(vol.grid[f]);
  constexpr double      margin = 1e-6; // of a voxel: far above the rounding of a crossing
  // The block column at s, its non-empty range along f, and the position
  // along f at which the ray leaves the band of columns around it (forward
  // or backward).
  auto column = [&](double s, bool forward, OffsetValueType * lo, OffsetValueType * hi, double * exit) {
    OffsetValueType b[2];
    *exit = forward ? std::numeric_limits<double>::infinity() : -std::numeric_limits<double>::infinity();
    for (unsigned j = 0; j < 2; ++j)
    {
      const double          u = uA[j] + (s - sA) * slope[j];
      const OffsetValueType last = static_cast<OffsetValueType>(vol.grid[axes[j]]) - 1;
      b[j] = std::min(std::max<OffsetValueType>(static_cast<OffsetValueType>(std::floor(u * invB)), 0), last);
      if (slope[j] != 0.0)
      {
        // The band's face ahead: one block beyond the column's.
        const bool   up = (slope[j] > 0.0) == forward;
        const double face = static_cast<double>(up ? (b[j] + 2) * B : (b[j] - 1) * B);
        const double t = sA + (face - uA[j]) * inv[j];
        *exit = forward ? std::min(*exit, t) : std::max(*exit, t);
      }
    }
    const SizeValueType c = static_cast<SizeValueType>(b[0]) + vol.grid[axes[0]] * static_cast<SizeValueType>(b[1]);
    *lo = vol.columns[2 * c];
    *hi = vol.columns[2 * c + 1];
  };
  OffsetValueType bf = std::max<OffsetValueType>(static_cast<OffsetValueType>(std::floor(sA * invB)), 0);
  for (;;)
  {
    if (static_cast<double>(bf * B) >= sB || bf >= gridF)
    {
      *first = 1;
      *last = 0;
      return;
    }
    OffsetValueType lo, hi;
    double          exit;
    column(std::max(sA, static_cast<double>(bf * B)), true, &lo, &hi, &exit);
    if (lo <= bf && bf <= hi)
    {
      break;
    }
    // The blocks that lie wholly before the band's exit, at least this one.
    OffsetValueType next = bf + 1;
    if (exit < std::numeric_limits<double>::infinity())
    {
      next = std::max(next, static_cast<OffsetValueType>(std::floor((exit - margin) * invB)));
    }
    else
    {
      next = gridF;
    }
    if (lo <= hi && bf < lo)
    {
      next = std::min(next, lo);
    }
    bf = next;
  }
  *first = bf;
  OffsetValueType bl = std::min(static_cast<OffsetValueType>(std::ceil(sB * invB)) - 1, gridF - 1);
  while (bl > bf)
  {
    OffsetValueType lo, hi;
    double          exit;
    column(std::min(sB, static_cast<double>((bl + 1) * B)), false, &lo, &hi, &exit);
    if (lo <= bl && bl <= hi)
    {
      break;
    }
    OffsetValueType next = bl - 1;
    if (exit > -std::numeric_limits<double>::infinity())
    {
      next = std::min(next, static_cast<OffsetValueType>(std::ceil((exit + margin) * invB)) - 1);
    }
    else
    {
      next = bf;
    }
    if (lo <= hi && bl > hi)
    {
      next = std::max(next, hi);
    }
    bl = std::max(next, bf);
  }
  *last = bl;
}

/** Siddon's exact radiological path walked slab by slab along axis f, the
 * cache's fastest (stride[f] == 1, d[f] != 0), in the order of increasing
 * f (the integral does not depend on the direction). The ray crosses every
 * plane of f, and the other two axes' planes rarely (at most once per slab
 * each where SlabWalkPays), so the integral is the sum of the value each slab
 * starts in times its length, plus at each crossing of another axis's plane
 * at f coordinate s, in the slab k, the change of value times k + 1 - s; the
 * first and last slabs' partial lengths come off at the ends. Between two
 * crossings the slabs are one contiguous run in memory, summed at once
 * (RunSums). Each crossing's position comes from its plane w, as
 * w / slope + (sA - uA / slope); the two axes' crossings are taken in order
 * of position. The empty ends
 * (SlabWalkEmptyEnds, when vol.columns is given; the flags must then be
 * dilated) are jumped over: the walk is placed past them exactly as it
 * would be there, and the values it skips are zeros, so the result does not
 * depend on the skipping, bit for bit. The same integral as the
 * voxel-by-voxel walk (SiddonWithSkipping) to rounding. Returns the integral
 * of mu over lambda (multiply by the ray's length for mm). */
template <typename TCacheValue>
double
SiddonSlabWalk(const double v0[3], const double d[3], double la, double lb, const SiddonVolume<TCacheValue> & vol)
{
  const unsigned f = vol.f, axes[2] = { f == 0 ? 1u : 0u, f == 2 ? 1u : 2u };
  // The segment by increasing f, from its end A.
  const double lA = d[f] > 0.0 ? la : lb;
  const double sA = v0[f] + lA * d[f];
  const double sB = v0[f] + (d[f] > 0.0 ? lb : la) * d[f];
  if (!(sB > sA))
  {
    return 0.0;
  }
  // Along a1, a2: u = uA + (s - sA) slope; the plane w is crossed at
  // s = w inv + base (inv = 0, base = infinity: never).
  double uA[2], slope[2], inv[2], base[2];
  for (unsigned j = 0; j < 2; ++j)
  {
    slope[j] = d[axes[j]] / d[f];
    uA[j] = v0[axes[j]] + lA * d[axes[j]];
    inv[j] = slope[j] != 0.0 ? 1.0 / slope[j] : 0.0;
    base[j] = slope[j] != 0.0 ? sA - uA[j] * inv[j] : std::numeric_limits<double>::infinity();
  }
  double s0 = sA, s1 = sB; // the part walked
  if (vol.columns)
  {
    OffsetValueType first, last;
    SlabWalkEmptyEnds(SiddonVolume<void>{ nullptr, vol.n, vol.stride, vol.nonEmpty, vol.grid, vol.B, f, vol.columns },
                      sA,
                      sB,
                      uA,
                      slope,
                      inv,
                      &first,
                      &last);
    if (first > last)
    {
      return 0.0;
    }
    s0 = std::max(sA, static_cast<double>(first * static_cast<OffsetValueType>(vol.B)));
    s1 = std::min(sB, static_cast<double>((last + 1) * static_cast<OffsetValueType>(vol.B)));
    if (!(s1 > s0))
    {
      return 0.0;
    }
  }
  // Along a1, a2: the cell at s0, the next plane w the ray crosses (step
  // +-1) and its position sn; every crossing before s0 made, none at or
  // after it (as the walk from sA would be at s0).
  constexpr double    inf = std::numeric_limits<double>::infinity();
  OffsetValueType     cell[2], w[2], step[2];
  double              sn[2];
  const TCacheValue * row = vol.mu;
  OffsetValueType     rowStep[2];
  for (unsigned j = 0; j < 2; ++j)
  {
    const unsigned        a = axes[j];
    const OffsetValueType hi = static_cast<OffsetValueType>(vol.n[a]) - 1;
    OffsetValueType       c = static_cast<OffsetValueType>(std::floor(uA[j] + (s0 - sA) * slope[j]));
    step[j] = slope[j] > 0.0 ? 1 : (slope[j] < 0.0 ? -1 : 0);
    sn[j] = inf;
    w[j] = 0;
    if (step[j] != 0)
    {
      // From the cell's plane ahead: back while the plane before it is not
      // crossed yet (at or after s0), on while it is.
      auto            position = [&](OffsetValueType plane) { return static_cast<double>(plane) * inv[j] + base[j]; };
      OffsetValueType plane = step[j] > 0 ? c + 1 : c;
      while (position(plane - step[j]) >= s0)
      {
        plane -= step[j];
      }
      while (position(plane) < s0)
      {
        plane += step[j];
      }
      w[j] = plane;
      sn[j] = position(plane);
      c = step[j] > 0 ? plane - 1 : plane;
    }
    cell[j] = std::min(std::max<OffsetValueType>(c, 0), hi);
    row += cell[j] * vol.stride[a];
    rowStep[j] = step[j] * vol.stride[a];
  }

  // The crossings in registers (one loop-carried chain: the comparison, a
  // plane's step and its position).
  double               w0 = static_cast<double>(w[0]), w1 = static_cast<double>(w[1]), sn0 = sn[0], sn1 = sn[1];
  const double         step0 = static_cast<double>(step[0]), step1 = static_cast<double>(step[1]);
  const TCacheValue *  muEnd = vol.mu + vol.n[0] * vol.n[1] * vol.n[2];
  RunSums<TCacheValue> sums;
  // The first and last slabs, kA and kB, and the parts of them outside [s0, s1].
  const OffsetValueType kA = static_cast<OffsetValueType>(std::floor(s0));
  const OffsetValueType kB = static_cast<OffsetValueType>(std::ceil(s1)) - 1;
  double                corr = -(static_cast<double>(row[kA]) * (s0 - static_cast<double>(kA)));
  OffsetValueType       kNext = kA; // the next slab to add along the current row
  for (;;)
  {
    const bool   second = sn1 < sn0;
    const double sc = second ? sn1 : sn0;
    if (!(sc < s1))
    {
      break;
    }
    const OffsetValueType kc = static_cast<OffsetValueType>(sc); // sc >= 0
    sums.Add(row + kNext, kc - kNext + 1, muEnd);
    const OffsetValueType rs = second ? rowStep[1] : rowStep[0];
    const TCacheValue *   next = row + rs;
    corr += (static_cast<double>(next[kc]) - static_cast<double>(row[kc])) * (static_cast<double>(kc + 1) - sc);
    row = next;
    kNext = kc + 1;
    w0 += second ? 0.0 : step0;
    w1 += second ? step1 : 0.0;
    sn0 = w0 * inv[0] + base[0];
    sn1 = w1 * inv[1] + base[1];
#if defined(__GNUC__)
    __builtin_prefetch(row + rowStep[0] + static_cast<OffsetValueType>(std::min(sn0, s1)));
    __builtin_prefetch(row + rowStep[1] + static_cast<OffsetValueType>(std::min(sn1, s1)));
#endif
  }
  sums.Add(row + kNext, kB - kNext + 1, muEnd);
  corr -= static_cast<double>(row[kB]) * (static_cast<double>(kB + 1) - s1);
  return (sums.Total() + corr) / std::abs(d[f]);
}
} // namespace DRRImageFilterDetail
} // namespace itk

#endif
