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
// by itkDRRRayTraversal.h), with its empty-block skipping at the ray's ends,
// and the 16-bit cache held as running sums (RunningQ16).

#include "itkIntTypes.h"

#include <algorithm>
#include <cassert>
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

/** floor(x) and ceil(x) as integers, inline (for |x| < 2^63; the same
 * values as std::floor and std::ceil, which SSE2 code calls in libm, its
 * registers saved around each call). */
inline OffsetValueType
FloorToOffset(double x)
{
  const OffsetValueType t = static_cast<OffsetValueType>(x); // toward zero
  return t - (x < static_cast<double>(t) ? 1 : 0);
}
inline OffsetValueType
CeilToOffset(double x)
{
  const OffsetValueType t = static_cast<OffsetValueType>(x);
  return t + (x > static_cast<double>(t) ? 1 : 0);
}

/** The 16-bit cache as running sums: element i holds (q[0] + ... + q[i])
 * mod 2^16 over the whole buffer in memory order (q the cache's values,
 * q[-1] = 0 in front of it: AttenuationBuffer's lead), so that a value is
 * the difference of two neighbours, and a run of at most RunningQ16Run
 * values along the fastest axis, whose sum stays below 2^16 while every
 * q <= RunningQ16MaxValue, is the difference of its ends: one subtraction
 * instead of a masked sum. The same exact integers as the plain 16-bit
 * cache, so the same integrals, bit for bit. */
struct RunningQ16
{
  std::uint16_t s;
};
constexpr std::uint16_t   RunningQ16MaxValue = 4095; // 16 of them sum below 2^16
constexpr OffsetValueType RunningQ16Run = 16;

/** The value q[i] of running sums: the difference of two neighbours. */
inline std::uint16_t
RunningQ16Value(const RunningQ16 * mu, OffsetValueType i)
{
  return static_cast<std::uint16_t>(mu[i].s - mu[i - 1].s);
}

/** The cache value at element i (decoded from the running sums). */
inline double
CacheValueAt(const float * mu, OffsetValueType i)
{
  return static_cast<double>(mu[i]);
}
inline double
CacheValueAt(const std::uint16_t * mu, OffsetValueType i)
{
  return static_cast<double>(mu[i]);
}
inline double
CacheValueAt(const RunningQ16 * mu, OffsetValueType i)
{
  return static_cast<double>(RunningQ16Value(mu, i));
}

/** a[i] - b[i] (exact: the values are integers or floats), converted once for
 * the integers. */
inline double
CacheDifferenceAt(const float * a, const float * b, OffsetValueType i)
{
  return static_cast<double>(a[i]) - static_cast<double>(b[i]);
}
inline double
CacheDifferenceAt(const std::uint16_t * a, const std::uint16_t * b, OffsetValueType i)
{
  return static_cast<double>(static_cast<int>(a[i]) - static_cast<int>(b[i]));
}
inline double
CacheDifferenceAt(const RunningQ16 * a, const RunningQ16 * b, OffsetValueType i)
{
  return static_cast<double>(static_cast<int>(RunningQ16Value(a, i)) - static_cast<int>(RunningQ16Value(b, i)));
}

/** The work items of MakeRunningQ16 and UndoRunningQ16: `values` in
 * chunks of `size` (the last one up to the end). */
struct RunningQ16Chunks
{
  SizeValueType values, size, count;
  RunningQ16Chunks(SizeValueType n, SizeValueType chunkSize)
    : values(n)
    , size(std::max<SizeValueType>(chunkSize, 1))
    , count((n + size - 1) / size)
  {}
  SizeValueType
  Begin(SizeValueType c) const
  {
    return c * size;
  }
  SizeValueType
  End(SizeValueType c) const
  {
    return std::min(values, (c + 1) * size);
  }
};

/** Turns a plain 16-bit cache of `count` values (with one zero value in
 * front, at q[-1]) into running sums (RunningQ16), if every value is at most
 * RunningQ16MaxValue; false (the cache unchanged) if not. The work comes in
 * chunks of `chunkSize` values: `parallel(n, fn)` runs fn(k) for k in
 * [0, n) (fn(k) for distinct k touch distinct values). */
template <typename TParallel>
bool
MakeRunningQ16(std::uint16_t * q, SizeValueType count, SizeValueType chunkSize, TParallel && parallel)
{
  static_assert(RunningQ16Run * RunningQ16MaxValue < 65536, "a run of RunningQ16Run values must not wrap");
  static_assert((RunningQ16MaxValue & (RunningQ16MaxValue + 1)) == 0, "the bound is 2^k - 1");
  const RunningQ16Chunks     chunks(count, chunkSize);
  std::vector<std::uint16_t> total(chunks.count), ored(chunks.count);
  // Each chunk's sum (mod 2^16) and whether a value exceeds the bound (the
  // bitwise or of its values has a bit above it).
  parallel(chunks.count, [&](SizeValueType c) {
    const std::uint16_t *       p = q + chunks.Begin(c);
    const std::uint16_t * const e = q + chunks.End(c);
    std::uint16_t               sum = 0, bits = 0;
#if defined(__SSE2__)
    __m128i sums = _mm_setzero_si128(), ors = _mm_setzero_si128();
    for (; e - p >= 8; p += 8)
    {
      const __m128i v = _mm_loadu_si128(reinterpret_cast<const __m128i *>(p));
      sums = _mm_add_epi16(sums, v);
      ors = _mm_or_si128(ors, v);
    }
    alignas(16) std::uint16_t lane[2][8];
    _mm_store_si128(reinterpret_cast<__m128i *>(lane[0]), sums);
    _mm_store_si128(reinterpret_cast<__m128i *>(lane[1]), ors);
    for (unsigned k = 0; k < 8; ++k)
    {
      sum = static_cast<std::uint16_t>(sum + lane[0][k]);
      bits = static_cast<std::uint16_t>(bits | lane[1][k]);
    }
#endif
    for (; p != e; ++p)
    {
      sum = static_cast<std::uint16_t>(sum + *p);
      bits = static_cast<std::uint16_t>(bits | *p);
    }
    total[c] = sum;
    ored[c] = bits;
  });
  for (const std::uint16_t bits : ored)
  {
    if (bits > RunningQ16MaxValue)
    {
      return false;
    }
  }
  std::uint16_t before = 0; // the running sum in front of each chunk
  for (SizeValueType c = 0; c < chunks.count; ++c)
  {
    const std::uint16_t t = total[c];
    total[c] = before;
    before = static_cast<std::uint16_t>(before + t);
  }
  parallel(chunks.count, [&](SizeValueType c) {
    std::uint16_t *       p = q + chunks.Begin(c);
    std::uint16_t * const e = q + chunks.End(c);
    std::uint16_t         sum = total[c];
#if defined(__SSE2__)
    // Eight at a time: the prefix sums within the register in three shifted
    // additions, plus the sum before them in every lane.
    __m128i carry = _mm_set1_epi16(static_cast<short>(sum));
    for (; e - p >= 8; p += 8)
    {
      __m128i v = _mm_loadu_si128(reinterpret_cast<const __m128i *>(p));
      v = _mm_add_epi16(v, _mm_slli_si128(v, 2));
      v = _mm_add_epi16(v, _mm_slli_si128(v, 4));
      v = _mm_add_epi16(v, _mm_slli_si128(v, 8));
      v = _mm_add_epi16(v, carry);
      _mm_storeu_si128(reinterpret_cast<__m128i *>(p), v);
      const __m128i last = _mm_shufflehi_epi16(v, 0xFF); // lane 7 in lanes 4 to 7
      carry = _mm_unpackhi_epi64(last, last);
    }
    sum = static_cast<std::uint16_t>(_mm_extract_epi16(carry, 0));
#endif
    for (; p != e; ++p)
    {
      sum = static_cast<std::uint16_t>(sum + *p);
      *p = sum;
    }
  });
  return true;
}

/** The plain values back from MakeRunningQ16's running sums, in place
 * (q[-1] must be 0), for a method that reads the values themselves; the
 * work as in MakeRunningQ16. */
template <typename TParallel>
void
UndoRunningQ16(std::uint16_t * q, SizeValueType count, SizeValueType chunkSize, TParallel && parallel)
{
  const RunningQ16Chunks     chunks(count, chunkSize);
  std::vector<std::uint16_t> before(chunks.count); // the sum in front of each chunk, read before any is changed
  for (SizeValueType c = 0; c < chunks.count; ++c)
  {
    before[c] = q[static_cast<OffsetValueType>(chunks.Begin(c)) - 1];
  }
  parallel(chunks.count, [&](SizeValueType c) {
    std::uint16_t *       p = q + chunks.Begin(c);
    std::uint16_t * const e = q + chunks.End(c);
    std::uint16_t         previous = before[c];
#if defined(__SSE2__)
    __m128i last = _mm_cvtsi32_si128(previous); // the sum before p in lane 0
    for (; e - p >= 8; p += 8)
    {
      const __m128i v = _mm_loadu_si128(reinterpret_cast<const __m128i *>(p));
      _mm_storeu_si128(reinterpret_cast<__m128i *>(p), _mm_sub_epi16(v, _mm_or_si128(_mm_slli_si128(v, 2), last)));
      last = _mm_srli_si128(v, 14);
    }
    previous = static_cast<std::uint16_t>(_mm_cvtsi128_si32(last));
#endif
    for (; p != e; ++p)
    {
      const std::uint16_t sum = *p;
      *p = static_cast<std::uint16_t>(sum - previous);
      previous = sum;
    }
  });
}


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
      OffsetValueType c = FloorToOffset(v0[a] + te * d[a]) - 2 * step[a];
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
 * slab walk jump over a column's empty ends (SlabWalkEmptyEnds). */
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
struct RunSums<RunningQ16>
{
  std::uint64_t m_Sum{ 0 };

  /** p[-1] must exist (it does in a cache: its lead, or the row before);
   * n >= 0 (0 adds p[-1] - p[-1]). */
  void
  Add(const RunningQ16 * p, OffsetValueType n, const RunningQ16 *)
  {
    assert(n >= 0);
    for (; n > RunningQ16Run; n -= RunningQ16Run, p += RunningQ16Run)
    {
      m_Sum += static_cast<std::uint16_t>(p[RunningQ16Run - 1].s - p[-1].s);
    }
    m_Sum += static_cast<std::uint16_t>(p[n - 1].s - p[-1].s);
  }

  double
  Total() const
  {
    return static_cast<double>(m_Sum);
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
  auto column = [&](double s, OffsetValueType b[2], OffsetValueType * lo, OffsetValueType * hi) {
    for (unsigned j = 0; j < 2; ++j)
    {
      const double          u = uA[j] + (s - sA) * slope[j];
      const OffsetValueType last = static_cast<OffsetValueType>(vol.grid[axes[j]]) - 1;
      // u >= 0 in the grid (a conversion is floor there), and clamped.
      b[j] = std::min(std::max<OffsetValueType>(static_cast<OffsetValueType>(u * invB), 0), last);
    }
    const SizeValueType c = static_cast<SizeValueType>(b[0]) + vol.grid[axes[0]] * static_cast<SizeValueType>(b[1]);
    *lo = vol.columns[2 * c];
    *hi = vol.columns[2 * c + 1];
  };
  auto exitOf = [&](const OffsetValueType b[2], bool forward) {
    double exit = forward ? std::numeric_limits<double>::infinity() : -std::numeric_limits<double>::infinity();
    for (unsigned j = 0; j < 2; ++j)
    {
      if (slope[j] != 0.0)
      {
        // The band's face ahead: one block beyond the column's.
        const bool   up = (slope[j] > 0.0) == forward;
        const double face = static_cast<double>(up ? (b[j] + 2) * B : (b[j] - 1) * B);
        const double t = sA + (face - uA[j]) * inv[j];
        exit = forward ? std::min(exit, t) : std::max(exit, t);
      }
    }
    // Never (nearly parallel): past the grid's end.
    return std::min(std::max(exit, -Bd), static_cast<double>(gridF + 1) * Bd);
  };
  OffsetValueType bf = std::max<OffsetValueType>(static_cast<OffsetValueType>(sA * invB), 0); // sA >= 0
  for (;;)
  {
    if (static_cast<double>(bf * B) >= sB || bf >= gridF)
    {
      *first = 1;
      *last = 0;
      return;
    }
    OffsetValueType b[2], lo, hi;
    column(std::max(sA, static_cast<double>(bf * B)), b, &lo, &hi);
    if (lo <= bf && bf <= hi)
    {
      break;
    }
    const double exit = exitOf(b, true);
    // The blocks that lie wholly before the band's exit, at least this one.
    // (toward zero is floor where it matters: past bf + 1 >= 1)
    OffsetValueType next = std::max(bf + 1, static_cast<OffsetValueType>((exit - margin) * invB));
    if (lo <= hi && bf < lo)
    {
      next = std::min(next, lo);
    }
    bf = next;
  }
  *first = bf;
  OffsetValueType bl = std::min(CeilToOffset(sB * invB) - 1, gridF - 1);
  while (bl > bf)
  {
    OffsetValueType b[2], lo, hi;
    column(std::min(sB, static_cast<double>((bl + 1) * B)), b, &lo, &hi);
    if (lo <= bl && bl <= hi)
    {
      break;
    }
    const double    exit = exitOf(b, false);
    OffsetValueType next = std::min(bl - 1, CeilToOffset((exit + margin) * invB) - 1);
    if (lo <= hi && bl > hi)
    {
      next = std::max(next, hi);
    }
    bl = std::max(next, bf);
  }
  *last = bl;
}

/** The state of one slab walk (SiddonSlabWalk), so that two rays can be
 * walked crossing by crossing in turn (SiddonSlabWalkPair). */
template <typename TCacheValue>
class SlabWalker
{
public:
  /** Places the walk at the start of its non-empty part; false when the
   * integral is 0 (nothing to walk). */
  bool
  Start(const double v0[3], const double d[3], double la, double lb, const SiddonVolume<TCacheValue> & vol)
  {
    const unsigned f = vol.f, axes[2] = { f == 0 ? 1u : 0u, f == 2 ? 1u : 2u };
    // The segment by increasing f, from its end A.
    const double lA = d[f] > 0.0 ? la : lb;
    const double sA = v0[f] + lA * d[f];
    const double sB = v0[f] + (d[f] > 0.0 ? lb : la) * d[f];
    if (!(sB > sA))
    {
      return false;
    }
    const double invF = 1.0 / d[f];
    m_PerF = std::abs(invF); // lambda per unit of f
    // Along a1, a2: u = uA + (s - sA) slope (uA: m_U); the plane w is crossed at
    // s = (w - uA) inv + base (base = sA; inv = 0, base = infinity: never).
    double slope[2];
    for (unsigned j = 0; j < 2; ++j)
    {
      slope[j] = d[axes[j]] * invF;
      m_U[j] = v0[axes[j]] + lA * d[axes[j]];
      m_Inv[j] = slope[j] != 0.0 ? d[f] / d[axes[j]] : 0.0;
      m_Base[j] = slope[j] != 0.0 ? sA : std::numeric_limits<double>::infinity();
    }
    double s0 = sA, s1 = sB; // the part walked
    if (vol.columns)
    {
      OffsetValueType first, last;
      SlabWalkEmptyEnds(SiddonVolume<void>{ nullptr, vol.n, vol.stride, vol.nonEmpty, vol.grid, vol.B, f, vol.columns },
                        sA,
                        sB,
                        m_U,
                        slope,
                        m_Inv,
                        &first,
                        &last);
      if (first > last)
      {
        return false;
      }
      s0 = std::max(sA, static_cast<double>(first * static_cast<OffsetValueType>(vol.B)));
      s1 = std::min(sB, static_cast<double>((last + 1) * static_cast<OffsetValueType>(vol.B)));
      if (!(s1 > s0))
      {
        return false;
      }
    }
    m_S1 = s1;
    // Along a1, a2: the cell at s0, the next plane w the ray crosses (step
    // +-1) and its position sn; every crossing before s0 made, none at or
    // after it (as the walk from sA would be at s0).
    m_Row = vol.mu;
    for (unsigned j = 0; j < 2; ++j)
    {
      const unsigned        a = axes[j];
      const OffsetValueType hi = static_cast<OffsetValueType>(vol.n[a]) - 1;
      OffsetValueType       c = FloorToOffset(m_U[j] + (s0 - sA) * slope[j]);
      const OffsetValueType step = slope[j] > 0.0 ? 1 : (slope[j] < 0.0 ? -1 : 0);
      m_Sn[j] = std::numeric_limits<double>::infinity();
      m_W[j] = 0.0;
      if (step != 0)
      {
        // From the cell's plane ahead: back while the plane before it is not
        // crossed yet (at or after s0), on while it is.
        auto position = [&](OffsetValueType plane) {
          return (static_cast<double>(plane) - m_U[j]) * m_Inv[j] + m_Base[j];
        };
        OffsetValueType plane = step > 0 ? c + 1 : c;
        while (position(plane - step) >= s0)
        {
          plane -= step;
        }
        while (position(plane) < s0)
        {
          plane += step;
        }
        m_W[j] = static_cast<double>(plane);
        m_Sn[j] = position(plane);
        c = step > 0 ? plane - 1 : plane;
      }
      m_Row += std::min(std::max<OffsetValueType>(c, 0), hi) * vol.stride[a];
      m_RowStep[j] = step * vol.stride[a];
      m_Step[j] = static_cast<double>(step);
    }
    m_MuEnd = vol.mu + vol.n[0] * vol.n[1] * vol.n[2];
    // The first and last slabs, kA and kB, and the parts of them outside [s0, s1].
    const OffsetValueType kA = FloorToOffset(s0);
    m_KB = CeilToOffset(s1) - 1;
    m_Corr = -(CacheValueAt(m_Row, kA) * (s0 - static_cast<double>(kA)));
    m_KNext = kA;
    return true;
  }

  /** The next crossing (the runs of slabs up to it, its change of value);
   * false, without a change, when there is none before the end. */
  bool
  Step()
  {
    const bool   second = m_Sn[1] < m_Sn[0];
    const double sc = second ? m_Sn[1] : m_Sn[0];
    if (!(sc < m_S1))
    {
      return false;
    }
    const OffsetValueType kc = static_cast<OffsetValueType>(sc); // sc >= 0
    m_Sums.Add(m_Row + m_KNext, kc - m_KNext + 1, m_MuEnd);
    const TCacheValue * next = m_Row + (second ? m_RowStep[1] : m_RowStep[0]);
    m_Corr += CacheDifferenceAt(next, m_Row, kc) * (static_cast<double>(kc + 1) - sc);
    m_Row = next;
    m_KNext = kc + 1;
    m_W[0] += second ? 0.0 : m_Step[0];
    m_W[1] += second ? m_Step[1] : 0.0;
    m_Sn[0] = (m_W[0] - m_U[0]) * m_Inv[0] + m_Base[0];
    m_Sn[1] = (m_W[1] - m_U[1]) * m_Inv[1] + m_Base[1];
#if defined(__GNUC__)
    // The rows the next crossing may enter, there: the processor cannot
    // foresee these jumps.
    __builtin_prefetch(m_Row + m_RowStep[0] + static_cast<OffsetValueType>(std::min(m_Sn[0], m_S1)));
    __builtin_prefetch(m_Row + m_RowStep[1] + static_cast<OffsetValueType>(std::min(m_Sn[1], m_S1)));
#endif
    return true;
  }

  /** The integral of mu over lambda, after the last Step(). */
  double
  Finish()
  {
    m_Sums.Add(m_Row + m_KNext, m_KB - m_KNext + 1, m_MuEnd);
    m_Corr -= CacheValueAt(m_Row, m_KB) * (static_cast<double>(m_KB + 1) - m_S1);
    return (m_Sums.Total() + m_Corr) * m_PerF;
  }

private:
  double               m_Sn[2], m_W[2], m_Step[2], m_U[2], m_Inv[2], m_Base[2];
  double               m_S1, m_Corr, m_PerF;
  const TCacheValue *  m_Row;
  const TCacheValue *  m_MuEnd;
  OffsetValueType      m_RowStep[2], m_KNext, m_KB;
  RunSums<TCacheValue> m_Sums;
};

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
 * sA + (w - uA) / slope; the two axes' crossings are taken in order of
 * position. The empty ends (SlabWalkEmptyEnds, when vol.columns is
 * given; the flags must then be dilated) are jumped over: the walk is placed
 * past them exactly as it would be there, and the values it skips are
 * zeros, so the result does not depend on the skipping, bit for bit. The
 * same integral as the voxel-by-voxel walk (SiddonWithSkipping) to
 * rounding. Returns the integral of mu over lambda (multiply by the ray's
 * length for mm). */
template <typename TCacheValue>
double
SiddonSlabWalk(const double v0[3], const double d[3], double la, double lb, const SiddonVolume<TCacheValue> & vol)
{
  SlabWalker<TCacheValue> walk;
  if (!walk.Start(v0, d, la, lb, vol))
  {
    return 0.0;
  }
  while (walk.Step())
  {}
  return walk.Finish();
}

/** SiddonSlabWalk of two rays, crossing by crossing in turn: the
 * processor overlaps one ray's reads of new rows with the other's work (some
 * 5 % faster on two threads). The same results, bit for bit. */
template <typename TCacheValue>
void
SiddonSlabWalkPair(const double                      v0A[3],
                   const double                      dA[3],
                   double                            laA,
                   double                            lbA,
                   const double                      v0B[3],
                   const double                      dB[3],
                   double                            laB,
                   double                            lbB,
                   const SiddonVolume<TCacheValue> & vol,
                   double *                          resultA,
                   double *                          resultB)
{
  SlabWalker<TCacheValue> a, b;
  bool                    inA = a.Start(v0A, dA, laA, lbA, vol);
  bool                    inB = b.Start(v0B, dB, laB, lbB, vol);
  const bool              startedA = inA, startedB = inB;
  while (inA && inB)
  {
    inA = a.Step();
    inB = b.Step();
  }
  while (inA && a.Step())
  {}
  while (inB && b.Step())
  {}
  *resultA = startedA ? a.Finish() : 0.0;
  *resultB = startedB ? b.Finish() : 0.0;
}
} // namespace DRRImageFilterDetail
} // namespace itk

#endif
