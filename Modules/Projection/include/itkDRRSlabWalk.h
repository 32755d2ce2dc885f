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
 * (BlockColumnRanges; nullptr: the block walks go block by block). */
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

/** The block walks of the slab walk (empty blocks skipped at the ray's start
 * and end): the block grid, the ray's steps and crossing times (b inv - offset
 * for a boundary b, as in the walks), and the column ranges along the slab
 * axis f (BlockColumnRanges; nullptr: block by block only). */
struct SlabWalkBlocks
{
  const double *          v0;
  const double *          d;
  const OffsetValueType * step;
  const double *          inv;
  const double *          offset;
  const unsigned char *   nonEmpty;
  const SizeValueType *   grid;
  OffsetValueType         B;
  unsigned                f;
  const std::int32_t *    columns;

  double
  Crossing(unsigned a, OffsetValueType b) const
  {
    return static_cast<double>(b) * inv[a] - offset[a];
  }
  // The faces by which the walk enters and leaves block k along a.
  OffsetValueType
  Entry(unsigned a, OffsetValueType k) const
  {
    return step[a] > 0 ? k * B : (k + 1) * B;
  }
  OffsetValueType
  Exit(unsigned a, OffsetValueType k) const
  {
    return step[a] > 0 ? (k + 1) * B : k * B;
  }
  bool
  InGrid(unsigned a, OffsetValueType k) const
  {
    return k >= 0 && k < static_cast<OffsetValueType>(grid[a]);
  }
  bool
  NonEmpty(const OffsetValueType block[3]) const
  {
    return nonEmpty[(block[2] * static_cast<OffsetValueType>(grid[1]) + block[1]) *
                      static_cast<OffsetValueType>(grid[0]) +
                    block[0]];
  }
  // The first and last non-empty block along f of the column holding block.
  void
  Column(const OffsetValueType block[3], OffsetValueType * lo, OffsetValueType * hi) const
  {
    *lo = 0;
    *hi = static_cast<OffsetValueType>(grid[f]) - 1;
    if (columns)
    {
      const unsigned      a1 = f == 0 ? 1 : 0, a2 = f == 2 ? 1 : 2;
      const SizeValueType c = static_cast<SizeValueType>(block[a1]) + grid[a1] * static_cast<SizeValueType>(block[a2]);
      *lo = columns[2 * c];
      *hi = columns[2 * c + 1];
    }
  }
  // The block along f that the walk is in when it crosses the face of axis
  // ec at tc (the faces of f before tc crossed, at tc those of a lower axis):
  // from the position at tc, checked against the faces' times; from is where
  // the search starts and toward which it may not go back past.
  OffsetValueType
  BlockAt(double tc, unsigned ec, OffsetValueType from, bool forward) const
  {
    auto            before = [&](double t) { return t < tc || (t == tc && f < ec); };
    OffsetValueType k = static_cast<OffsetValueType>(std::floor((v0[f] + tc * d[f]) / static_cast<double>(B)));
    k = ((step[f] > 0) == forward) ? std::max(k, from) : std::min(k, from);
    if (forward)
    {
      while (k != from && !before(Crossing(f, Entry(f, k))))
      {
        k -= step[f];
      }
      while (before(Crossing(f, Exit(f, k))))
      {
        k += step[f];
      }
    }
    else
    {
      while (k != from && before(Crossing(f, Exit(f, k))))
      {
        k += step[f];
      }
      while (!before(Crossing(f, Entry(f, k))))
      {
        k -= step[f];
      }
    }
    return k;
  }
};

/** From the empty block `block`, the first non-empty block the walk enters
 * before lb (at time *te across a face of axis *e; block updated): block by
 * block as SiddonWithSkipping (the face that comes first, the lower axis on
 * a tie), but across a column's empty blocks in one step. False if none. */
inline bool
LeadingEmptyBlocks(const SlabWalkBlocks & w, double lb, OffsetValueType block[3], double * te, unsigned * e)
{
  constexpr double inf = std::numeric_limits<double>::infinity();
  const unsigned   f = w.f, a1 = f == 0 ? 1 : 0, a2 = f == 2 ? 1 : 2;
  double           tb[3];
  for (unsigned a = 0; a < 3; ++a)
  {
    tb[a] = w.step[a] != 0 ? w.Crossing(a, w.Exit(a, block[a])) : inf;
  }
  for (;;)
  {
    OffsetValueType lo, hi;
    w.Column(block, &lo, &hi);
    const bool extentAhead = w.step[f] > 0 ? block[f] < lo : block[f] > hi;
    const bool noneAhead = w.step[f] > 0 ? block[f] > hi : block[f] < lo;
    if (extentAhead || noneAhead)
    {
      const unsigned ec = tb[a1] <= tb[a2] ? a1 : a2; // where the ray leaves the column
      const double   tc = tb[ec];
      if (extentAhead)
      {
        const OffsetValueType target = w.step[f] > 0 ? lo : hi;
        const double          tf = w.Crossing(f, w.Entry(f, target));
        if (tf < tc || (tf == tc && f < ec))
        {
          if (tf >= lb)
          {
            return false;
          }
          block[f] = target;
          *te = tf;
          *e = f;
          return true;
        }
      }
      if (tc >= lb)
      {
        return false;
      }
      block[f] = w.BlockAt(tc, ec, block[f], true);
      block[ec] += w.step[ec];
      if (!w.InGrid(f, block[f]) || !w.InGrid(ec, block[ec]))
      {
        return false;
      }
      tb[f] = w.Crossing(f, w.Exit(f, block[f]));
      tb[ec] = w.Crossing(ec, w.Exit(ec, block[ec]));
      if (w.NonEmpty(block))
      {
        *te = tc;
        *e = ec;
        return true;
      }
      continue;
    }
    const unsigned a = (tb[0] <= tb[1] && tb[0] <= tb[2]) ? 0 : (tb[1] <= tb[2] ? 1 : 2);
    const double   t = tb[a];
    if (t >= lb)
    {
      return false;
    }
    block[a] += w.step[a];
    if (!w.InGrid(a, block[a]))
    {
      return false;
    }
    tb[a] = w.Crossing(a, w.Exit(a, block[a]));
    if (w.NonEmpty(block))
    {
      *te = t;
      *e = a;
      return true;
    }
  }
}

/** Where the run of empty blocks at the end of the ray [la, lb] begins: the
 * face (time *tEnd, axis *eEnd) across which the walk leaves the last
 * non-empty block, found by walking the blocks backward from lb (the face
 * that comes last, the higher axis on a tie: the walk's order reversed; a
 * column's empty blocks in one step). A face is crossed by the walk when its
 * time is before lb. Returns false (no clipping) when the block at lb is
 * non-empty or the walk back reaches the start. */
inline bool
TrailingEmptyBlocks(const SlabWalkBlocks & w, double la, double lb, double * tEnd, unsigned * eEnd)
{
  constexpr double inf = std::numeric_limits<double>::infinity();
  const unsigned   f = w.f, a1 = f == 0 ? 1 : 0, a2 = f == 2 ? 1 : 2;
  OffsetValueType  block[3];
  double           tb[3];
  for (unsigned a = 0; a < 3; ++a)
  {
    const OffsetValueType last = static_cast<OffsetValueType>(w.grid[a]) - 1;
    OffsetValueType k = static_cast<OffsetValueType>(std::floor((w.v0[a] + lb * w.d[a]) / static_cast<double>(w.B)));
    k = std::min(std::max<OffsetValueType>(k, 0), last);
    if (w.step[a] != 0)
    {
      // The block the walk is in at lb: every face before lb crossed, none after.
      while (w.InGrid(a, k + w.step[a]) && w.Crossing(a, w.Exit(a, k)) < lb)
      {
        k += w.step[a];
      }
      while (w.InGrid(a, k) && !(w.Crossing(a, w.Entry(a, k)) < lb))
      {
        k -= w.step[a];
      }
      if (!w.InGrid(a, k))
      {
        return false;
      }
    }
    block[a] = k;
    tb[a] = w.step[a] != 0 ? w.Crossing(a, w.Entry(a, k)) : -inf;
  }
  if (w.NonEmpty(block))
  {
    return false;
  }
  for (;;)
  {
    OffsetValueType lo, hi;
    w.Column(block, &lo, &hi);
    const bool extentBehind = w.step[f] > 0 ? block[f] > hi : block[f] < lo;
    const bool noneBehind = w.step[f] > 0 ? block[f] < lo : block[f] > hi;
    if (extentBehind || noneBehind)
    {
      const unsigned ec = tb[a2] >= tb[a1] ? a2 : a1; // where the ray entered the column
      const double   tc = tb[ec];
      if (extentBehind)
      {
        const OffsetValueType target = w.step[f] > 0 ? hi : lo;
        const double          tf = w.Crossing(f, w.Exit(f, target));
        if (tf > tc || (tf == tc && f > ec))
        {
          if (!(tf > la))
          {
            return false;
          }
          *tEnd = tf;
          *eEnd = f;
          return true;
        }
      }
      if (!(tc > la))
      {
        return false;
      }
      block[f] = w.BlockAt(tc, ec, block[f], false);
      block[ec] -= w.step[ec];
      if (!w.InGrid(f, block[f]) || !w.InGrid(ec, block[ec]))
      {
        return false;
      }
      tb[f] = w.Crossing(f, w.Entry(f, block[f]));
      tb[ec] = w.Crossing(ec, w.Entry(ec, block[ec]));
      if (w.NonEmpty(block))
      {
        *tEnd = tc;
        *eEnd = ec;
        return true;
      }
      continue;
    }
    const unsigned a = (tb[2] >= tb[1] && tb[2] >= tb[0]) ? 2 : (tb[1] >= tb[0] ? 1 : 0);
    const double   t = tb[a];
    if (!(t > la))
    {
      return false;
    }
    block[a] -= w.step[a];
    if (!w.InGrid(a, block[a]))
    {
      return false;
    }
    tb[a] = w.Crossing(a, w.Entry(a, block[a]));
    if (w.NonEmpty(block))
    {
      *tEnd = t;
      *eEnd = a;
      return true;
    }
  }
}

/** The slab (cell of axis f) that a walk in direction step is in at the
 * position p >= 0 along f (on a plane, the cell beyond it): the slab walk's
 * first guess, which it checks against the planes' crossing times. */
inline OffsetValueType
SlabOf(double p, OffsetValueType step)
{
  const OffsetValueType k = static_cast<OffsetValueType>(p);
  return step > 0 ? k : k - (static_cast<double>(k) == p ? 1 : 0);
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
      const __m128i count = _mm_set1_epi16(static_cast<short>(n)); // 0 to 16 left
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

/** Siddon's exact radiological path as SiddonWithSkipping computes it (the
 * same voxels, crossing times and ties, the lower axis first), walked slab
 * by slab along axis f, the cache's fastest (stride[f] == 1, d[f] != 0). The
 * ray crosses every plane of f at equal intervals D = 1 / |d[f]|, and the
 * other two axes' planes rarely (a few times per slab at most), so the
 * integral is summed as D times the sum of the value each slab starts in,
 * plus, at each crossing of another axis at time t in a slab that ends at T,
 * the change of value times (T - t), and the first and last slabs' partial
 * lengths: the voxels between two crossings of the other axes are one
 * contiguous run in memory, summed at once. Mathematically the same sum as
 * the voxel-by-voxel walk; it differs from SiddonWithSkipping by rounding
 * only. The empty blocks at the ray's start and end are skipped
 * (LeadingEmptyBlocks, TrailingEmptyBlocks; by columns where `columns`, from
 * BlockColumnRanges, is given); the skipped voxels would add exact zeros (the
 * 16-bit sum is an integer, the float one is added in order), so the result
 * does not depend on the skipping. Returns the integral of mu over lambda
 * (multiply by the ray's length for mm). */
template <typename TCacheValue>
double
SiddonSlabWalk(const double v0[3], const double d[3], double la, double lb, const SiddonVolume<TCacheValue> & vol)
{
  const unsigned        f = vol.f; // the slab axis
  constexpr double      inf = std::numeric_limits<double>::infinity();
  const OffsetValueType Bo = static_cast<OffsetValueType>(vol.B);
  RayStart              ray(v0, d, la, vol.n);
  auto                  crossing = [&](unsigned a, double b) { return b * ray.inv[a] - ray.offset[a]; };
  // The boundary that the walk crosses next along a from cell c.
  auto next = [&](unsigned a, OffsetValueType c) { return static_cast<double>(ray.step[a] > 0 ? c + 1 : c); };

  // Sums: of the values the slabs start in (an integer for 16-bit values), and
  // of the corrections in double.
  RunSums<TCacheValue> sums;
  double               corr = 0.0;
  bool                 skipped = false;
  const SlabWalkBlocks blocks{ v0, d, ray.step, ray.inv, ray.offset, vol.nonEmpty, vol.grid, Bo, f, vol.columns };
  {
    OffsetValueType block[3];
    for (unsigned a = 0; a < 3; ++a)
    {
      block[a] = ray.cell[a] / Bo;
    }
    if (!blocks.NonEmpty(block))
    {
      // The first non-empty block, entered at te across a face of axis e.
      unsigned e;
      double   te;
      if (!LeadingEmptyBlocks(blocks, lb, block, &te, &e))
      {
        return 0.0;
      }
      // The walk's state just before that crossing: along e the last cell of
      // the empty block, along the others as the walk reaches te. Every voxel
      // behind is empty: both sums are 0.
      ray.cell[e] = ray.step[e] > 0 ? block[e] * Bo - 1 : block[e] * Bo + Bo;
      if (!ray.PlaceAt(v0, d, te, e))
      {
        return 0.0;
      }
      skipped = true;
    }
  }

  // The two other axes, a1 < a2, their next crossings t1, t2 (at boundaries
  // w1, w2) and memory steps.
  const unsigned        a1 = f == 0 ? 1 : 0, a2 = f == 2 ? 1 : 2;
  const OffsetValueType s12[2] = { ray.step[a1] * vol.stride[a1], ray.step[a2] * vol.stride[a2] };
  OffsetValueType       idx = ray.cell[0] * vol.stride[0] + ray.cell[1] * vol.stride[1] + ray.cell[2] * vol.stride[2];
  double                w12[2] = { next(a1, ray.cell[a1]), next(a2, ray.cell[a2]) };
  double t12[2] = { ray.step[a1] != 0 ? crossing(a1, w12[0]) : inf, ray.step[a2] != 0 ? crossing(a2, w12[1]) : inf };
  const double          b12[2] = { static_cast<double>(ray.step[a1]), static_cast<double>(ray.step[a2]) };
  const double          inv12[2] = { ray.inv[a1], ray.inv[a2] }, offset12[2] = { ray.offset[a1], ray.offset[a2] };
  const unsigned        axis12[2] = { a1, a2 };
  const OffsetValueType sf = ray.step[f];
  OffsetValueType       kf = ray.cell[f]; // the slab the walk is in
  // The walk ends before the crossing (tEnd, axis eEnd): at lb before every
  // crossing there, or where the trailing empty blocks begin.
  double   tEnd = lb;
  unsigned eEnd = 0;
  TrailingEmptyBlocks(blocks, la, lb, &tEnd, &eEnd);
  const TCacheValue * muEnd = vol.mu + vol.n[0] * vol.n[1] * vol.n[2];
  auto                add = [&](const TCacheValue * p, OffsetValueType k) { sums.Add(p, k, muEnd); };
  if (!skipped)
  {
    // The first slab from la only.
    add(vol.mu + idx, 1);
    corr = -(static_cast<double>(vol.mu[idx]) * (la - crossing(f, next(f, kf) - static_cast<double>(sf))));
  }
  for (;;)
  {
    // The next crossing, of a1 (j = 0, also on a tie) or a2 (j = 1), or the
    // end; the slabs up to the one it is in.
    const unsigned j = t12[1] < t12[0] ? 1 : 0;
    const double   te = t12[j];
    const bool     end = te >= tEnd && (te > tEnd || axis12[j] >= eEnd);
    const double   ts = end ? tEnd : te;
    const unsigned as = end ? eEnd : axis12[j];
    // The planes of f crossed before it (at ts, those of a lower axis first,
    // as SiddonWithSkipping and the block walks order them): the slab k from
    // the position at ts, checked against the planes' times.
    auto            before = [&](double t) { return t < ts || (t == ts && f < as); };
    OffsetValueType k = SlabOf(v0[f] + ts * d[f], sf);
    k = sf > 0 ? std::max(k, kf) : std::min(k, kf);
    while (k != kf && !before(crossing(f, next(f, k) - static_cast<double>(sf))))
    {
      k -= sf;
    }
    double T = crossing(f, next(f, k)); // the slab's end
    while (before(T))
    {
      k += sf;
      T = crossing(f, next(f, k));
    }
    const OffsetValueType runLength = (k - kf) * sf;
    add(sf > 0 ? vol.mu + idx + 1 : vol.mu + idx - runLength, runLength);
    idx += runLength * sf;
    kf = k;
    if (end)
    {
      corr -= static_cast<double>(vol.mu[idx]) * (T - tEnd);
      break;
    }
    const OffsetValueType s = s12[j];
    corr += (static_cast<double>(vol.mu[idx + s]) - static_cast<double>(vol.mu[idx])) * (T - te);
    idx += s;
    w12[j] += b12[j];
    t12[j] = w12[j] * inv12[j] - offset12[j];
  }
  return sums.Total() * std::abs(ray.inv[f]) + corr;
}
} // namespace DRRImageFilterDetail
} // namespace itk

#endif
