/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkDRRAttenuationCacheFill_h
#define itkDRRAttenuationCacheFill_h

// The fill of DRRImageFilter's 16-bit attenuation cache from a 16-bit CT (an
// implementation header, included by itkDRRImageFilter.hxx).

#include "itkIntTypes.h"

#include <algorithm>
#include <cstdint>
#include <vector>
#include <type_traits>
#if defined(__SSE2__)
#  include <emmintrin.h>
#endif

namespace itk
{
namespace DRRImageFilterDetail
{
/** q = HU + 1000 for HU >= lowestKept, else 0 (every signed HU of at most 16
 * bits fits), of the input rows r in [0, nr) (row r at s0 + r * srcRow) and
 * columns x in [xa, xb), written to d0 + x * dx + r * dy. Returns whether any
 * q is non-zero. A cache whose fastest axis runs along the rows (dx == 1)
 * takes row by row, contiguous both ways; one whose fastest axis runs across
 * them (dy == 1) takes 8 x 8 tiles transposed in registers, so that the 8 rows
 * of a column fill one 16-byte store instead of 8 scattered ones. */
template <typename TInput>
inline bool
FillCompactBlock(const TInput *  s0,
                 OffsetValueType srcRow,
                 SizeValueType   xa,
                 SizeValueType   xb,
                 OffsetValueType nr,
                 std::uint16_t * d0,
                 OffsetValueType dx,
                 OffsetValueType dy,
                 long            lowestKept)
{
  auto q = [lowestKept](TInput hu) {
    const long v = static_cast<long>(hu);
    return v >= lowestKept ? static_cast<std::uint16_t>(v + 1000) : std::uint16_t{ 0 };
  };
  unsigned any = 0;
  if (dx == 1)
  {
    for (OffsetValueType r = 0; r < nr; ++r)
    {
      const TInput *  s = s0 + r * srcRow;
      std::uint16_t * d = d0 + r * dy;
      for (SizeValueType x = xa; x < xb; ++x)
      {
        const std::uint16_t m = q(s[x]);
        d[x] = m;
        any |= m;
      }
    }
    return any != 0;
  }
#if defined(__SSE2__)
  if constexpr (std::is_same<TInput, short>::value)
  {
    if (dy == 1 && nr == 8 && xb - xa == 8 && lowestKept <= 32767)
    {
      const __m128i above = _mm_set1_epi16(static_cast<short>(lowestKept - 1));
      const __m128i offset = _mm_set1_epi16(1000);
      __m128i       a[8];
      __m128i       all = _mm_setzero_si128();
      for (unsigned r = 0; r < 8; ++r)
      {
        const __m128i v = _mm_loadu_si128(reinterpret_cast<const __m128i *>(s0 + r * srcRow + xa));
        // v + 1000 wraps to the same 16 bits as the unsigned q.
        a[r] = _mm_and_si128(_mm_cmpgt_epi16(v, above), _mm_add_epi16(v, offset));
        all = _mm_or_si128(all, a[r]);
      }
      // 8 x 8 transpose: column c of the tile is rows 0..7 of input column xa + c.
      __m128i t[8], u[8];
      for (unsigned k = 0; k < 4; ++k)
      {
        t[2 * k] = _mm_unpacklo_epi16(a[2 * k], a[2 * k + 1]);
        t[2 * k + 1] = _mm_unpackhi_epi16(a[2 * k], a[2 * k + 1]);
      }
      for (unsigned k = 0; k < 2; ++k)
      {
        u[4 * k] = _mm_unpacklo_epi32(t[4 * k], t[4 * k + 2]);
        u[4 * k + 1] = _mm_unpackhi_epi32(t[4 * k], t[4 * k + 2]);
        u[4 * k + 2] = _mm_unpacklo_epi32(t[4 * k + 1], t[4 * k + 3]);
        u[4 * k + 3] = _mm_unpackhi_epi32(t[4 * k + 1], t[4 * k + 3]);
      }
      for (unsigned c = 0; c < 4; ++c)
      {
        _mm_storeu_si128(reinterpret_cast<__m128i *>(d0 + static_cast<OffsetValueType>(xa + 2 * c) * dx),
                         _mm_unpacklo_epi64(u[c], u[c + 4]));
        _mm_storeu_si128(reinterpret_cast<__m128i *>(d0 + static_cast<OffsetValueType>(xa + 2 * c + 1) * dx),
                         _mm_unpackhi_epi64(u[c], u[c + 4]));
      }
      return _mm_movemask_epi8(_mm_cmpeq_epi8(all, _mm_setzero_si128())) != 0xFFFF;
    }
  }
#endif
  for (SizeValueType x = xa; x < xb; ++x)
  {
    const TInput *  s = s0 + x;
    std::uint16_t * d = d0 + static_cast<OffsetValueType>(x) * dx;
    for (OffsetValueType r = 0; r < nr; ++r)
    {
      const std::uint16_t m = q(s[r * srcRow]);
      d[r * dy] = m;
      any |= m;
    }
  }
  return any != 0;
}
/** The padded rows [ya, yb) of one inner padded slice of the compact cache
 * (`slice` is its first voxel, `stride` the cache's strides) from the input
 * slice `in` (nx x ny, x fastest): the zero border rows and columns, and q
 * block by block along x (B padded columns each, `blockColumns` of them), each
 * block's flag in `occupied` set when it holds a non-zero q. */
template <typename TInput>
inline void
FillCompactRows(const TInput *        in,
                SizeValueType         nx,
                std::uint16_t *       slice,
                const OffsetValueType stride[3],
                SizeValueType         ya,
                SizeValueType         yb,
                SizeValueType         paddedRows,
                unsigned              B,
                SizeValueType         blockColumns,
                unsigned char *       occupied,
                long                  lowestKept)
{
  const OffsetValueType sx = stride[0], sy = stride[1];
  const SizeValueType   px1 = nx + 2;
  for (const SizeValueType py : { ya, yb - 1 })
  {
    if (py == 0 || py == paddedRows - 1) // a border row
    {
      for (SizeValueType px = 0; px < px1; ++px)
      {
        slice[static_cast<OffsetValueType>(py) * sy + static_cast<OffsetValueType>(px) * sx] = 0;
      }
    }
  }
  ya = std::max<SizeValueType>(ya, 1);
  yb = std::min(yb, paddedRows - 1);
  if (yb <= ya)
  {
    return;
  }
  const OffsetValueType nr = static_cast<OffsetValueType>(yb - ya);
  std::uint16_t *       d0 = slice + static_cast<OffsetValueType>(ya) * sy;
  const TInput *        s0 = in + (ya - 1) * nx;
  for (OffsetValueType r = 0; r < nr; ++r)
  {
    d0[r * sy] = 0;
    d0[r * sy + static_cast<OffsetValueType>(px1 - 1) * sx] = 0;
  }
  for (SizeValueType kx = 0; kx < blockColumns; ++kx)
  {
    // Input columns x of the padded columns [kx B, (kx + 1) B) (x = px - 1).
    const SizeValueType xa = std::max<SizeValueType>(kx * B, 1) - 1;
    const SizeValueType xb = std::min<SizeValueType>((kx + 1) * B, nx + 1) - 1;
    if (xb > xa && FillCompactBlock(s0, static_cast<OffsetValueType>(nx), xa, xb, nr, d0 + sx, sx, sy, lowestKept))
    {
      occupied[kx] = 1;
    }
  }
}

/** nonEmpty: 1 for each block of the grid that is, or is one of the 26
 * neighbours of, a block flagged in `occupied`. */
inline void
DilateBlockFlags(const std::vector<unsigned char> & occupied,
                 const SizeValueType                grid[3],
                 std::vector<unsigned char> &       nonEmpty)
{
  const OffsetValueType gx = grid[0], gy = grid[1], gz = grid[2];
  nonEmpty.assign(occupied.size(), 0);
  for (OffsetValueType z = 0; z < gz; ++z)
  {
    for (OffsetValueType y = 0; y < gy; ++y)
    {
      for (OffsetValueType x = 0; x < gx; ++x)
      {
        if (!occupied[(z * gy + y) * gx + x])
        {
          continue;
        }
        for (OffsetValueType dz = std::max<OffsetValueType>(z - 1, 0); dz <= std::min(z + 1, gz - 1); ++dz)
        {
          for (OffsetValueType dy = std::max<OffsetValueType>(y - 1, 0); dy <= std::min(y + 1, gy - 1); ++dy)
          {
            for (OffsetValueType dx = std::max<OffsetValueType>(x - 1, 0); dx <= std::min(x + 1, gx - 1); ++dx)
            {
              nonEmpty[(dz * gy + dy) * gx + dx] = 1;
            }
          }
        }
      }
    }
  }
}
} // namespace DRRImageFilterDetail
} // namespace itk

#endif
