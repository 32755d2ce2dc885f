/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkDRRRayTraversal_h
#define itkDRRRayTraversal_h

// The ray traversals of DRRImageFilter (an implementation header, included by
// itkDRRImageFilter.hxx): the cell walk of a regular grid, Siddon's exact
// radiological path voxel by voxel with empty-block skipping, and the choice
// between it and the slab walk (itkDRRSlabWalk.h) for each ray.

#include "itkDRRSlabWalk.h"
#include "itkIntTypes.h"

#include <algorithm>
#include <cmath>
#include <limits>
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
SiddonWithSkipping(const double v0[3], const double d[3], double la, double lb, const SiddonVolume<TCacheValue> & vol)
{
  constexpr double      inf = std::numeric_limits<double>::infinity();
  const OffsetValueType Bo = static_cast<OffsetValueType>(vol.B);
  const OffsetValueType blockStride[3] = { 1,
                                           static_cast<OffsetValueType>(vol.grid[0]),
                                           static_cast<OffsetValueType>(vol.grid[0] * vol.grid[1]) };
  RayStart              ray(v0, d, la, vol.n);
  OffsetValueType       block[3], lastBlock[3];
  for (unsigned a = 0; a < 3; ++a)
  {
    lastBlock[a] = static_cast<OffsetValueType>(vol.grid[a]) - 1;
  }
  // The time at which the ray crosses the boundary b (an integer) of axis a.
  auto crossing = [&](unsigned a, double b) { return b * ray.inv[a] - ray.offset[a]; };

  // The voxel walk's state: the next boundary w and its crossing time t per
  // axis, the voxels r left in the current block, the voxel and block offsets.
  const OffsetValueType sx = ray.step[0] * vol.stride[0], sy = ray.step[1] * vol.stride[1],
                        sz = ray.step[2] * vol.stride[2];
  const double bx = static_cast<double>(ray.step[0]), by = static_cast<double>(ray.step[1]),
               bz = static_cast<double>(ray.step[2]);
  double          tx, ty, tz, wx, wy, wz;
  OffsetValueType rx, ry, rz, idx, blockIndex;
  auto            place = [&]() {
    double          w[3], t[3];
    OffsetValueType r[3];
    idx = 0;
    blockIndex = 0;
    for (unsigned a = 0; a < 3; ++a)
    {
      block[a] = ray.cell[a] / Bo;
      w[a] = static_cast<double>(ray.step[a] > 0 ? ray.cell[a] + 1 : ray.cell[a]);
      t[a] = ray.step[a] != 0 ? crossing(a, w[a]) : inf;
      const OffsetValueType inBlock = ray.cell[a] - block[a] * Bo;
      r[a] = ray.step[a] > 0 ? Bo - inBlock : inBlock + 1; // never reaches 0 when step is 0
      idx += ray.cell[a] * vol.stride[a];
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
    if (!vol.nonEmpty[blockIndex])
    {
      // Where the walk is now, from its next boundaries.
      const double w[3] = { wx, wy, wz };
      for (unsigned a = 0; a < 3; ++a)
      {
        if (ray.step[a] != 0)
        {
          ray.cell[a] = static_cast<OffsetValueType>(w[a]) - (ray.step[a] > 0 ? 1 : 0);
        }
      }
      // Block by block (crossing the face that comes first, the lower axis
      // on a tie) to the first non-empty block.
      double tb[3];
      for (unsigned a = 0; a < 3; ++a)
      {
        tb[a] = ray.step[a] != 0
                  ? crossing(a, static_cast<double>(ray.step[a] > 0 ? (block[a] + 1) * Bo : block[a] * Bo))
                  : inf;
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
        block[e] += ray.step[e];
        if (block[e] < 0 || block[e] > lastBlock[e])
        {
          return sum;
        }
        blockIndex += ray.step[e] * blockStride[e];
        tb[e] = crossing(e, static_cast<double>(ray.step[e] > 0 ? (block[e] + 1) * Bo : block[e] * Bo));
      } while (!vol.nonEmpty[blockIndex]);
      // Place the walk at te: across the face along e, along the others as
      // the walk reaches te.
      ray.cell[e] = ray.step[e] > 0 ? block[e] * Bo : block[e] * Bo + Bo - 1;
      if (!ray.PlaceAt(v0, d, te, e))
      {
        return sum;
      }
      if (ray.cell[e] > ray.hi[e])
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
          return sum + CacheValueAt(vol.mu, idx) * (lb - lambda);
        }
        sum += CacheValueAt(vol.mu, idx) * (tx - lambda);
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
          return sum + CacheValueAt(vol.mu, idx) * (lb - lambda);
        }
        sum += CacheValueAt(vol.mu, idx) * (ty - lambda);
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
          return sum + CacheValueAt(vol.mu, idx) * (lb - lambda);
        }
        sum += CacheValueAt(vol.mu, idx) * (tz - lambda);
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
    block[crossed] += ray.step[crossed];
    if (block[crossed] < 0 || block[crossed] > lastBlock[crossed])
    {
      return sum;
    }
    blockIndex += ray.step[crossed] * blockStride[crossed];
  }
}
/** Whether the slab walk pays for a ray along d with slab axis f: each
 * crossing of the other two axes costs it a few voxel steps of the
 * voxel-by-voxel walk, each plane of f a fraction of one, so it is the
 * faster while those crossings, (|d[a1]| + |d[a2]|) / |d[f]| a plane, are
 * few (20 views around the CT in one process: a bound of 0.5 takes 2.36 to
 * 2.47 s, 0.75 2.47 s, 1 2.6 s). */
inline bool
SlabWalkPays(const double d[3], unsigned f)
{
  const double adf = std::abs(d[f]);
  return adf > 0.0 && std::abs(d[(f + 1) % 3]) + std::abs(d[(f + 2) % 3]) <= 0.5 * adf;
}

/** Siddon's path of one ray: the slab walk along the cache's fastest axis f
 * where it pays (SlabWalkPays), else the voxel-by-voxel walk. */
template <typename TCacheValue>
double
SiddonRay(const double v0[3], const double d[3], double la, double lb, const SiddonVolume<TCacheValue> & vol)
{
  if (vol.stride[vol.f] == 1 && SlabWalkPays(d, vol.f))
  {
    return SiddonSlabWalk(v0, d, la, lb, vol);
  }
  return SiddonWithSkipping(v0, d, la, lb, vol);
}
} // namespace DRRImageFilterDetail
} // namespace itk

#endif
