/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkDRRRayTraversal_h
#define itkDRRRayTraversal_h

// The ray traversals of DRRImageFilter (an implementation header, included by
// itkDRRImageFilter.hxx): the cell walk of a regular grid and Siddon's exact
// radiological path with empty-block skipping.

#include "itkIntTypes.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <type_traits>
#if defined(__SSE2__)
#  include <emmintrin.h>
#endif
#include <type_traits>

namespace itk
{
namespace DRRImageFilterDetail
{
/** Walks the unit cells of a regular grid (cell k covers [k, k+1) along each
 * axis, k in [0, n)) crossed by the segment w(lambda) = w0 + lambda dw,
 * lambda in [la, lb], in order (3D DDA, Amanatides and Woo), and calls
 * visit(cell, linearIndex, lambda0, lambda1) for each piece. The visitor
 * returns nothing. The first cell is clamped into the grid so that segments
 * that start on the grid boundary are handled. */
template <typename TVisitor>
inline void
WalkGrid(const double          w0[3],
         const double          dw[3],
         double                la,
         double                lb,
         const SizeValueType   n[3],
         const OffsetValueType stride[3],
         TVisitor &&           visit)
{
  OffsetValueType  cell[3];
  OffsetValueType  step[3];
  double           tMax[3];
  double           tDelta[3];
  OffsetValueType  linear = 0;
  constexpr double inf = std::numeric_limits<double>::infinity();
  for (unsigned a = 0; a < 3; ++a)
  {
    const double    w = w0[a] + la * dw[a];
    double          fl = std::floor(w);
    OffsetValueType c = static_cast<OffsetValueType>(fl);
    if (dw[a] < 0.0 && fl == w)
    {
      --c; // exactly on a boundary going down: the cell below
    }
    c = std::min<OffsetValueType>(std::max<OffsetValueType>(c, 0), static_cast<OffsetValueType>(n[a]) - 1);
    cell[a] = c;
    linear += c * stride[a];
    if (dw[a] > 0.0)
    {
      step[a] = 1;
      tDelta[a] = 1.0 / dw[a];
      tMax[a] = (static_cast<double>(c + 1) - w0[a]) / dw[a];
    }
    else if (dw[a] < 0.0)
    {
      step[a] = -1;
      tDelta[a] = -1.0 / dw[a];
      tMax[a] = (static_cast<double>(c) - w0[a]) / dw[a];
    }
    else
    {
      step[a] = 0;
      tDelta[a] = inf;
      tMax[a] = inf;
    }
  }
  double lambda = la;
  for (;;)
  {
    const unsigned axis = (tMax[0] < tMax[1]) ? (tMax[0] < tMax[2] ? 0 : 2) : (tMax[1] < tMax[2] ? 1 : 2);
    const double   next = std::min(tMax[axis], lb);
    if (next > lambda)
    {
      visit(cell, linear, lambda, next);
      lambda = next;
    }
    if (tMax[axis] >= lb)
    {
      return;
    }
    cell[axis] += step[axis];
    if (cell[axis] < 0 || cell[axis] >= static_cast<OffsetValueType>(n[axis]))
    {
      return;
    }
    linear += step[axis] * stride[axis];
    tMax[axis] += tDelta[axis];
  }
}

/** Siddon's exact radiological path along c(lambda) = v0 + lambda d,
 * lambda in [la, lb], in voxel-cell coordinates (voxel k covers [k, k+1)
 * along each axis of the padded grid `n`), with empty-space skipping: the
 * voxels are grouped in blocks of B^3, and a run of blocks whose flag is 0
 * (all their mu are 0) is crossed block by block without visiting voxels.
 * One incremental 3D DDA (Amanatides and Woo) for the voxels. Every crossing
 * time comes from its boundary by the same formula, b / d - v0 / d, block
 * faces being voxel boundaries; after a jump the walk is placed exactly where
 * the voxel-by-voxel walk would be (all crossings before the jump's time
 * made, at that time only those of a lower axis, as the walk breaks ties), so
 * the result does not depend on the skipping at all: the skipped voxels would
 * add exact zeros. Returns the integral of mu over lambda (multiply by the
 * ray's length for mm). */
template <typename TCacheValue>
double
SiddonWithSkipping(const double          v0[3],
                   const double          d[3],
                   double                la,
                   double                lb,
                   const TCacheValue *   mu,
                   const SizeValueType   n[3],
                   const OffsetValueType stride[3],
                   const unsigned char * nonEmpty,
                   const SizeValueType   grid[3],
                   unsigned              B)
{
  constexpr double      inf = std::numeric_limits<double>::infinity();
  const OffsetValueType Bo = static_cast<OffsetValueType>(B);
  const OffsetValueType blockStride[3] = { 1,
                                           static_cast<OffsetValueType>(grid[0]),
                                           static_cast<OffsetValueType>(grid[0] * grid[1]) };
  OffsetValueType       step[3], cell[3], block[3], hi[3], lastBlock[3];
  double                inv[3], offset[3];
  for (unsigned a = 0; a < 3; ++a)
  {
    step[a] = d[a] > 0.0 ? 1 : (d[a] < 0.0 ? -1 : 0);
    inv[a] = step[a] != 0 ? 1.0 / d[a] : 0.0;
    offset[a] = v0[a] * inv[a];
    hi[a] = static_cast<OffsetValueType>(n[a]) - 1;
    lastBlock[a] = static_cast<OffsetValueType>(grid[a]) - 1;
    const double w = v0[a] + la * d[a];
    const double fl = std::floor(w);
    cell[a] = static_cast<OffsetValueType>(fl);
    if (step[a] < 0 && fl == w)
    {
      --cell[a]; // exactly on a boundary going down: the cell below
    }
    cell[a] = std::min(std::max<OffsetValueType>(cell[a], 0), hi[a]);
  }
  // The time at which the ray crosses the boundary b (an integer) of axis a.
  auto crossing = [&](unsigned a, double b) { return b * inv[a] - offset[a]; };

  // The voxel walk's state: the next boundary w and its crossing time t per
  // axis, the voxels r left in the current block, the voxel and block offsets.
  const OffsetValueType sx = step[0] * stride[0], sy = step[1] * stride[1], sz = step[2] * stride[2];
  const double bx = static_cast<double>(step[0]), by = static_cast<double>(step[1]), bz = static_cast<double>(step[2]);
  double       tx, ty, tz, wx, wy, wz;
  OffsetValueType rx, ry, rz, idx, blockIndex;
  auto            place = [&]() {
    double          w[3], t[3];
    OffsetValueType r[3];
    idx = 0;
    blockIndex = 0;
    for (unsigned a = 0; a < 3; ++a)
    {
      block[a] = cell[a] / Bo;
      w[a] = static_cast<double>(step[a] > 0 ? cell[a] + 1 : cell[a]);
      t[a] = step[a] != 0 ? crossing(a, w[a]) : inf;
      const OffsetValueType inBlock = cell[a] - block[a] * Bo;
      r[a] = step[a] > 0 ? Bo - inBlock : inBlock + 1; // never reaches 0 when step is 0
      idx += cell[a] * stride[a];
      blockIndex += block[a] * blockStride[a];
    }
    tx = t[0], ty = t[1], tz = t[2];
    wx = w[0], wy = w[1], wz = w[2];
    rx = r[0], ry = r[1], rz = r[2];
  };
  place();
  double lambda = la;
  double sum = 0.0;
  for (;;)
  {
    if (!nonEmpty[blockIndex])
    {
      // Where the walk is now, from its next boundaries.
      const double w[3] = { wx, wy, wz };
      for (unsigned a = 0; a < 3; ++a)
      {
        if (step[a] != 0)
        {
          cell[a] = static_cast<OffsetValueType>(w[a]) - (step[a] > 0 ? 1 : 0);
        }
      }
      // Block by block (crossing the face that comes first, the lower axis
      // on a tie) to the first non-empty block.
      double tb[3];
      for (unsigned a = 0; a < 3; ++a)
      {
        tb[a] =
          step[a] != 0 ? crossing(a, static_cast<double>(step[a] > 0 ? (block[a] + 1) * Bo : block[a] * Bo)) : inf;
      }
      unsigned e;
      double   te;
      do
      {
        e = (tb[0] <= tb[1] && tb[0] <= tb[2]) ? 0 : (tb[1] <= tb[2] ? 1 : 2);
        te = tb[e];
        if (te >= lb)
        {
          return sum;
        }
        block[e] += step[e];
        if (block[e] < 0 || block[e] > lastBlock[e])
        {
          return sum;
        }
        blockIndex += step[e] * blockStride[e];
        tb[e] = crossing(e, static_cast<double>(step[e] > 0 ? (block[e] + 1) * Bo : block[e] * Bo));
      } while (!nonEmpty[blockIndex]);
      // Place the walk at te: across the face along e, and along each other
      // axis the crossings the walk makes before te (at te those of a lower
      // axis), searched forward from a little before the position at te.
      cell[e] = step[e] > 0 ? block[e] * Bo : block[e] * Bo + Bo - 1;
      for (unsigned a = 0; a < 3; ++a)
      {
        if (a == e || step[a] == 0)
        {
          continue;
        }
        OffsetValueType c = static_cast<OffsetValueType>(std::floor(v0[a] + te * d[a])) - 2 * step[a];
        c = step[a] > 0 ? std::max(c, cell[a]) : std::min(c, cell[a]); // the walk never goes back
        for (;;)
        {
          const double t = crossing(a, static_cast<double>(step[a] > 0 ? c + 1 : c));
          if (!(t < te || (t == te && a < e)))
          {
            break;
          }
          c += step[a];
        }
        if (c < 0 || c > hi[a])
        {
          return sum;
        }
        cell[a] = c;
      }
      if (cell[e] > hi[e])
      {
        return sum;
      }
      lambda = te;
      place();
      continue;
    }
    // Walk the voxels of this non-empty block.
    unsigned crossed = 0;
    for (;;)
    {
      if (tx <= ty && tx <= tz)
      {
        if (tx >= lb)
        {
          return sum + static_cast<double>(mu[idx]) * (lb - lambda);
        }
        sum += static_cast<double>(mu[idx]) * (tx - lambda);
        lambda = tx;
        idx += sx;
        wx += bx;
        tx = crossing(0, wx);
        if (--rx == 0)
        {
          rx = Bo;
          crossed = 0;
          break;
        }
      }
      else if (ty <= tz)
      {
        if (ty >= lb)
        {
          return sum + static_cast<double>(mu[idx]) * (lb - lambda);
        }
        sum += static_cast<double>(mu[idx]) * (ty - lambda);
        lambda = ty;
        idx += sy;
        wy += by;
        ty = crossing(1, wy);
        if (--ry == 0)
        {
          ry = Bo;
          crossed = 1;
          break;
        }
      }
      else
      {
        if (tz >= lb)
        {
          return sum + static_cast<double>(mu[idx]) * (lb - lambda);
        }
        sum += static_cast<double>(mu[idx]) * (tz - lambda);
        lambda = tz;
        idx += sz;
        wz += bz;
        tz = crossing(2, wz);
        if (--rz == 0)
        {
          rz = Bo;
          crossed = 2;
          break;
        }
      }
    }
    // Into the next block along `crossed`.
    block[crossed] += step[crossed];
    if (block[crossed] < 0 || block[crossed] > lastBlock[crossed])
    {
      return sum;
    }
    blockIndex += step[crossed] * blockStride[crossed];
  }
}
/** Where the run of empty blocks at the end of the ray [la, lb] begins: the
 * face (time *tEnd, axis *eEnd) across which the walk leaves the last
 * non-empty block, found by walking the blocks backward from lb (the face
 * that comes last, the higher axis on a tie: the walk's order reversed). A
 * face is crossed by the walk when its time, from the same formula, is
 * before lb. Returns false (no clipping) when the block at lb is non-empty or
 * the walk back reaches the start. step, inv and offset as in the walks. */
inline bool
TrailingEmptyBlocks(const double          v0[3],
                    const double          d[3],
                    double                la,
                    double                lb,
                    const OffsetValueType step[3],
                    const double          inv[3],
                    const double          offset[3],
                    const unsigned char * nonEmpty,
                    const SizeValueType   grid[3],
                    unsigned              B,
                    double *              tEnd,
                    unsigned *            eEnd)
{
  constexpr double      inf = std::numeric_limits<double>::infinity();
  const OffsetValueType Bo = static_cast<OffsetValueType>(B);
  const OffsetValueType blockStride[3] = { 1,
                                           static_cast<OffsetValueType>(grid[0]),
                                           static_cast<OffsetValueType>(grid[0] * grid[1]) };
  auto crossing = [&](unsigned a, OffsetValueType b) { return static_cast<double>(b) * inv[a] - offset[a]; };
  // The faces ahead of and behind block k along a, in the walk's direction.
  auto            ahead = [&](unsigned a, OffsetValueType k) { return step[a] > 0 ? (k + 1) * Bo : k * Bo; };
  auto            behind = [&](unsigned a, OffsetValueType k) { return step[a] > 0 ? k * Bo : (k + 1) * Bo; };
  OffsetValueType block[3];
  OffsetValueType blockIndex = 0;
  double          tb[3];
  for (unsigned a = 0; a < 3; ++a)
  {
    const OffsetValueType last = static_cast<OffsetValueType>(grid[a]) - 1;
    OffsetValueType       k = static_cast<OffsetValueType>(std::floor((v0[a] + lb * d[a]) / static_cast<double>(B)));
    k = std::min(std::max<OffsetValueType>(k, 0), last);
    if (step[a] != 0)
    {
      // The block the walk is in at lb: every face before lb crossed, none after.
      while (k + step[a] >= 0 && k + step[a] <= last && crossing(a, ahead(a, k)) < lb)
      {
        k += step[a];
      }
      while (k >= 0 && k <= last && !(crossing(a, behind(a, k)) < lb))
      {
        k -= step[a];
      }
      if (k < 0 || k > last)
      {
        return false;
      }
    }
    block[a] = k;
    blockIndex += k * blockStride[a];
    tb[a] = step[a] != 0 ? crossing(a, behind(a, k)) : -inf;
  }
  if (nonEmpty[blockIndex])
  {
    return false;
  }
  for (;;)
  {
    const unsigned e = (tb[2] >= tb[1] && tb[2] >= tb[0]) ? 2 : (tb[1] >= tb[0] ? 1 : 0);
    if (!(tb[e] > la))
    {
      return false;
    }
    block[e] -= step[e];
    if (block[e] < 0 || block[e] >= static_cast<OffsetValueType>(grid[e]))
    {
      return false;
    }
    blockIndex -= step[e] * blockStride[e];
    if (nonEmpty[blockIndex])
    {
      *tEnd = tb[e];
      *eEnd = e;
      return true;
    }
    tb[e] = crossing(e, behind(e, block[e]));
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

/** The sum of the n cache values from p on (p, p + 1, ..., p + n - 1). The
 * 16-bit values add up exactly as integers (so any grouping gives the same
 * sum), 16 at a time in SSE2 registers (part of x86-64), the last 16 masked
 * (read only where they lie before end); the float values are added one
 * after another in double, in the order of the walk, so that runs of zeros
 * skipped or not change no bit. */
inline std::uint64_t
RunSum(const std::uint16_t * p, OffsetValueType n, const std::uint16_t * end)
{
#if defined(__SSE2__)
  if (p + ((n + 15) & ~OffsetValueType{ 15 }) <= end)
  {
    const __m128i zero = _mm_setzero_si128();
    __m128i       acc = zero;
    auto          add16 = [&](__m128i lo, __m128i hi) {
      acc = _mm_add_epi32(acc, _mm_add_epi32(_mm_unpacklo_epi16(lo, zero), _mm_unpackhi_epi16(lo, zero)));
      acc = _mm_add_epi32(acc, _mm_add_epi32(_mm_unpacklo_epi16(hi, zero), _mm_unpackhi_epi16(hi, zero)));
    };
    for (; n > 16; n -= 16, p += 16) // at most 514 / 16 rounds of 2 x 65535 a lane: no overflow
    {
      add16(_mm_loadu_si128(reinterpret_cast<const __m128i *>(p)),
            _mm_loadu_si128(reinterpret_cast<const __m128i *>(p + 8)));
    }
    const __m128i count = _mm_set1_epi16(static_cast<short>(n)); // 0 to 16 left
    const __m128i lane0 = _mm_setr_epi16(0, 1, 2, 3, 4, 5, 6, 7);
    const __m128i lane1 = _mm_setr_epi16(8, 9, 10, 11, 12, 13, 14, 15);
    add16(_mm_and_si128(_mm_loadu_si128(reinterpret_cast<const __m128i *>(p)), _mm_cmpgt_epi16(count, lane0)),
          _mm_and_si128(_mm_loadu_si128(reinterpret_cast<const __m128i *>(p + 8)), _mm_cmpgt_epi16(count, lane1)));
    acc = _mm_add_epi32(acc, _mm_shuffle_epi32(acc, _MM_SHUFFLE(1, 0, 3, 2)));
    acc = _mm_add_epi32(acc, _mm_shuffle_epi32(acc, _MM_SHUFFLE(2, 3, 0, 1)));
    return static_cast<std::uint32_t>(_mm_cvtsi128_si32(acc));
  }
#endif
  std::uint64_t s = 0;
  for (OffsetValueType k = 0; k < n; ++k)
  {
    s += p[k];
  }
  return s;
}

inline double
RunSum(const float * p, OffsetValueType n, double s, const float *)
{
  for (OffsetValueType k = 0; k < n; ++k)
  {
    s += static_cast<double>(p[k]);
  }
  return s;
}

/** Siddon's exact radiological path as SiddonWithSkipping computes it (the
 * same voxels, crossing times and ties, the lower axis first), walked slab
 * by slab along axis f, the cache's fastest (stride[f] == 1, d[f] != 0). The
 * ray crosses every plane of f at equal intervals D = 1 / |d[f]|, and the
 * other two axes' planes rarely (a few times per slab at most), so the
 * integral is summed as D times the sum of the value each slab starts in,
 * plus, at each crossing of another axis at time t in a slab that ends at T,
 * the change of value times (T - t), and the first and last slabs' partial
 * lengths: the voxels between two crossings of the other axes are one
 * contiguous run in memory, summed in one loop. Mathematically the same sum
 * as the voxel-by-voxel walk; it differs from SiddonWithSkipping by rounding
 * only. A run of empty blocks at the ray's start is skipped as there; the
 * skipped voxels would add exact zeros (the 16-bit sum is an integer), so the
 * result does not depend on the skipping. Returns the integral of mu over
 * lambda (multiply by the ray's length for mm). */
template <typename TCacheValue>
double
SiddonSlabWalk(const double          v0[3],
               const double          d[3],
               double                la,
               double                lb,
               const TCacheValue *   mu,
               const SizeValueType   n[3],
               const OffsetValueType stride[3],
               const unsigned char * nonEmpty,
               const SizeValueType   grid[3],
               unsigned              B,
               unsigned              f)
{
  constexpr double      inf = std::numeric_limits<double>::infinity();
  constexpr bool        exactSum = std::is_integral<TCacheValue>::value;
  const OffsetValueType Bo = static_cast<OffsetValueType>(B);
  OffsetValueType       step[3], cell[3], hi[3];
  double                inv[3], offset[3];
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
  auto crossing = [&](unsigned a, double b) { return b * inv[a] - offset[a]; };
  // The boundary that the walk crosses next along a from cell c.
  auto next = [&](unsigned a, OffsetValueType c) { return static_cast<double>(step[a] > 0 ? c + 1 : c); };

  // Sums: of the values the slabs start in (an integer for 16-bit values), and
  // of the corrections in double.
  std::uint64_t qSum = 0;
  double        muSum = 0.0;
  double        corr = 0.0;
  bool          skipped = false;
  {
    const OffsetValueType blockStride[3] = { 1,
                                             static_cast<OffsetValueType>(grid[0]),
                                             static_cast<OffsetValueType>(grid[0] * grid[1]) };
    OffsetValueType       block[3];
    OffsetValueType       blockIndex = 0;
    for (unsigned a = 0; a < 3; ++a)
    {
      block[a] = cell[a] / Bo;
      blockIndex += block[a] * blockStride[a];
    }
    if (!nonEmpty[blockIndex])
    {
      // Block by block (the face that comes first, the lower axis on a tie)
      // to the first non-empty block, entered at te across a face of axis e.
      double tb[3];
      for (unsigned a = 0; a < 3; ++a)
      {
        tb[a] =
          step[a] != 0 ? crossing(a, static_cast<double>(step[a] > 0 ? (block[a] + 1) * Bo : block[a] * Bo)) : inf;
      }
      unsigned e;
      double   te;
      do
      {
        e = (tb[0] <= tb[1] && tb[0] <= tb[2]) ? 0 : (tb[1] <= tb[2] ? 1 : 2);
        te = tb[e];
        if (te >= lb)
        {
          return 0.0;
        }
        block[e] += step[e];
        if (block[e] < 0 || block[e] >= static_cast<OffsetValueType>(grid[e]))
        {
          return 0.0;
        }
        blockIndex += step[e] * blockStride[e];
        tb[e] = crossing(e, static_cast<double>(step[e] > 0 ? (block[e] + 1) * Bo : block[e] * Bo));
      } while (!nonEmpty[blockIndex]);
      // The walk's state just before that crossing: along e the last cell of
      // the empty block; along each other axis the crossings made before te
      // (at te those of a lower axis), searched forward from a little before
      // the position at te. Every voxel behind is empty: both sums are 0.
      cell[e] = step[e] > 0 ? block[e] * Bo - 1 : block[e] * Bo + Bo;
      for (unsigned a = 0; a < 3; ++a)
      {
        if (a == e || step[a] == 0)
        {
          continue;
        }
        OffsetValueType c = static_cast<OffsetValueType>(std::floor(v0[a] + te * d[a])) - 2 * step[a];
        c = step[a] > 0 ? std::max(c, cell[a]) : std::min(c, cell[a]); // the walk never goes back
        for (;;)
        {
          const double t = crossing(a, next(a, c));
          if (!(t < te || (t == te && a < e)))
          {
            break;
          }
          c += step[a];
        }
        if (c < 0 || c > hi[a])
        {
          return 0.0;
        }
        cell[a] = c;
      }
      skipped = true;
    }
  }

  // The two other axes, a1 < a2, their next crossings t1, t2 (at boundaries
  // w1, w2) and memory steps.
  const unsigned        a1 = f == 0 ? 1 : 0, a2 = f == 2 ? 1 : 2;
  const OffsetValueType s12[2] = { step[a1] * stride[a1], step[a2] * stride[a2] };
  OffsetValueType       idx = cell[0] * stride[0] + cell[1] * stride[1] + cell[2] * stride[2];
  double                w12[2] = { next(a1, cell[a1]), next(a2, cell[a2]) };
  double         t12[2] = { step[a1] != 0 ? crossing(a1, w12[0]) : inf, step[a2] != 0 ? crossing(a2, w12[1]) : inf };
  const double   b12[2] = { static_cast<double>(step[a1]), static_cast<double>(step[a2]) };
  const double   inv12[2] = { inv[a1], inv[a2] }, offset12[2] = { offset[a1], offset[a2] };
  const unsigned axis12[2] = { a1, a2 };
  const OffsetValueType sf = step[f];
  OffsetValueType       kf = cell[f]; // the slab the walk is in
  // The walk ends before the crossing (tEnd, axis eEnd): at lb before every
  // crossing there, or where the trailing empty blocks begin.
  double   tEnd = lb;
  unsigned eEnd = 0;
  TrailingEmptyBlocks(v0, d, la, lb, step, inv, offset, nonEmpty, grid, B, &tEnd, &eEnd);
  const TCacheValue * muEnd = mu + n[0] * n[1] * n[2];
  auto                add = [&](const TCacheValue * p, OffsetValueType k) {
    if (exactSum)
    {
      qSum += RunSum(reinterpret_cast<const std::uint16_t *>(p), k, reinterpret_cast<const std::uint16_t *>(muEnd));
    }
    else
    {
      muSum = RunSum(reinterpret_cast<const float *>(p), k, muSum, reinterpret_cast<const float *>(muEnd));
    }
  };
  if (!skipped)
  {
    // The first slab from la only.
    add(mu + idx, 1);
    corr = -(static_cast<double>(mu[idx]) * (la - crossing(f, next(f, kf) - static_cast<double>(sf))));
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
    add(sf > 0 ? mu + idx + 1 : mu + idx - runLength, runLength);
    idx += runLength * sf;
    kf = k;
    if (end)
    {
      corr -= static_cast<double>(mu[idx]) * (T - tEnd);
      break;
    }
    const OffsetValueType s = s12[j];
    corr += (static_cast<double>(mu[idx + s]) - static_cast<double>(mu[idx])) * (T - te);
    idx += s;
    w12[j] += b12[j];
    t12[j] = w12[j] * inv12[j] - offset12[j];
  }
  return (exactSum ? static_cast<double>(qSum) : muSum) * std::abs(inv[f]) + corr;
}
/** Siddon's path of one ray: the slab walk along the cache's fastest axis f
 * where the ray runs mostly along it (then the slabs are short next to the
 * runs and D is small, so the sum keeps its precision), else the
 * voxel-by-voxel walk. */
template <typename TCacheValue>
double
SiddonRay(const double          v0[3],
          const double          d[3],
          double                la,
          double                lb,
          const TCacheValue *   mu,
          const SizeValueType   n[3],
          const OffsetValueType stride[3],
          const unsigned char * nonEmpty,
          const SizeValueType   grid[3],
          unsigned              B,
          unsigned              f)
{
  const double adf = std::abs(d[f]);
  if (stride[f] == 1 && adf > 0.0 && adf >= std::abs(d[(f + 1) % 3]) && adf >= std::abs(d[(f + 2) % 3]))
  {
    return SiddonSlabWalk(v0, d, la, lb, mu, n, stride, nonEmpty, grid, B, f);
  }
  return SiddonWithSkipping(v0, d, la, lb, mu, n, stride, nonEmpty, grid, B);
}
} // namespace DRRImageFilterDetail
} // namespace itk

#endif
