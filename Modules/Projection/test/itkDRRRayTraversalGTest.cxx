/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
// The slab walk (SiddonSlabWalk) against the voxel-by-voxel Siddon walk
// (SiddonWithSkipping) on random and degenerate rays through a padded grid
// of both cache types, without empty-block skipping and with it (the voxel
// walk block by block, the slab walk by columns), alone and in pairs, the
// 16-bit cache also as running sums; and the SSE2 run sums and the running
// sums' differences against a plain loop.
#include "itkDRRAttenuationCacheFill.h"
#include "itkDRRRayTraversal.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <numeric>
#include <random>
#include <string>
#include <vector>

namespace
{
using itk::OffsetValueType;
using itk::SizeValueType;
namespace detail = itk::DRRImageFilterDetail;

/** A padded grid (one zero voxel around n - 2 inner ones per axis) stored
 * with axis f fastest: random values in a few boxes, zero elsewhere (so that
 * whole blocks are empty), and its B^3 block flags. */
template <typename T>
struct Grid
{
  SizeValueType              n[3];
  OffsetValueType            stride[3];
  std::vector<T>             mu;
  SizeValueType              grid[3];
  unsigned                   B;
  std::vector<unsigned char> flags;   // 1 where a block holds a non-zero voxel
  std::vector<unsigned char> allOnes; // no skipping

  Grid(const SizeValueType inner[3], unsigned f, unsigned blockSize, std::mt19937 & rng)
    : B(blockSize)
  {
    const unsigned o1 = f == 0 ? 1 : 0, o2 = f == 2 ? 1 : 2;
    for (unsigned a = 0; a < 3; ++a)
    {
      n[a] = inner[a] + 2;
      grid[a] = (n[a] + B - 1) / B;
    }
    stride[f] = 1;
    stride[o1] = static_cast<OffsetValueType>(n[f]);
    stride[o2] = static_cast<OffsetValueType>(n[f] * n[o1]);
    mu.assign(n[0] * n[1] * n[2], T{ 0 });
    std::uniform_real_distribution<double> u(0.0, 1.0);
    for (int box = 0; box < 3; ++box)
    {
      OffsetValueType lo[3], hi[3];
      for (unsigned a = 0; a < 3; ++a)
      {
        lo[a] = 1 + static_cast<OffsetValueType>(u(rng) * 0.6 * static_cast<double>(inner[a]));
        hi[a] = std::min<OffsetValueType>(lo[a] + 2 + static_cast<OffsetValueType>(u(rng) * 0.5 * inner[a]),
                                          static_cast<OffsetValueType>(inner[a]));
      }
      for (OffsetValueType z = lo[2]; z <= hi[2]; ++z)
        for (OffsetValueType y = lo[1]; y <= hi[1]; ++y)
          for (OffsetValueType x = lo[0]; x <= hi[0]; ++x)
          {
            const double v = u(rng) < 0.1 ? 0.0 : 1.0 + 3000.0 * u(rng);
            mu[x * stride[0] + y * stride[1] + z * stride[2]] =
              std::is_integral<T>::value ? static_cast<T>(std::lround(v)) : static_cast<T>(v * 1e-5);
          }
    }
    flags.assign(grid[0] * grid[1] * grid[2], 0);
    allOnes.assign(flags.size(), 1);
    for (SizeValueType z = 0; z < n[2]; ++z)
      for (SizeValueType y = 0; y < n[1]; ++y)
        for (SizeValueType x = 0; x < n[0]; ++x)
        {
          if (mu[x * stride[0] + y * stride[1] + z * stride[2]] != T{ 0 })
          {
            flags[(z / B * grid[1] + y / B) * grid[0] + x / B] = 1;
          }
        }
  }
};

/** Clips v0 + lambda d, lambda in [0, 1], to the inner box [1, n - 1] of
 * every axis, as DRRImageFilter clips its rays; false if it misses. */
bool
Clip(const double v0[3], const double d[3], const SizeValueType n[3], double * la, double * lb)
{
  *la = 0.0;
  *lb = 1.0;
  for (unsigned a = 0; a < 3; ++a)
  {
    const double lo = 1.0, hi = static_cast<double>(n[a] - 1);
    if (d[a] == 0.0)
    {
      if (v0[a] < lo || v0[a] > hi)
      {
        return false;
      }
      continue;
    }
    double t0 = (lo - v0[a]) / d[a], t1 = (hi - v0[a]) / d[a];
    if (t0 > t1)
    {
      std::swap(t0, t1);
    }
    *la = std::max(*la, t0);
    *lb = std::min(*lb, t1);
  }
  return *lb > *la;
}

/** Random rays for the slab walk along f (|d[f]| the largest component): from
 * outside through the grid, from inside to inside, parallel to one or two
 * axes, on voxel planes, edges and corners, and with |d| equal along two or
 * three axes (crossings at the same times). */
std::vector<std::vector<double>>
MakeRays(const SizeValueType n[3], unsigned f, std::mt19937 & rng, int count)
{
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::vector<std::vector<double>>       rays; // v0[3], d[3]
  for (int k = 0; k < count; ++k)
  {
    const int           kind = k % 6;
    std::vector<double> r(6);
    double              target[3];
    for (unsigned a = 0; a < 3; ++a)
    {
      const double size = static_cast<double>(n[a]);
      target[a] = 1.0 + u(rng) * (size - 2.0);
      r[a] = (kind == 1 || kind == 4) ? 1.0 + u(rng) * (size - 2.0) : -0.5 * size + 2.0 * size * u(rng);
      if (kind >= 3)
      {
        // on voxel boundaries: integer start and end points
        target[a] = std::round(target[a]);
        r[a] = std::round(r[a]);
      }
    }
    // The start well before the grid along f (unless inside).
    if (kind != 1 && kind != 4)
    {
      r[f] = u(rng) < 0.5 ? -0.7 * static_cast<double>(n[f]) : 1.7 * static_cast<double>(n[f]);
      if (kind >= 3)
      {
        r[f] = std::round(r[f]);
      }
    }
    for (unsigned a = 0; a < 3; ++a)
    {
      r[3 + a] = target[a] - r[a];
    }
    if (kind == 2 || kind == 5)
    {
      // parallel to one axis other than f, or to f itself
      const unsigned a = (f + 1 + (k / 6) % 3) % 3;
      r[3 + a] = 0.0;
      if (a == f)
      {
        r[3 + (f + 1) % 3] = 0.0;
        r[3 + (f + 2) % 3] = 0.0;
        r[3 + f] = r[f] < 1.0 ? 3.0 * n[f] : -3.0 * n[f];
      }
    }
    if (kind == 4 && k % 12 == 4)
    {
      // |d| the same along all three axes: crossings coincide
      const double s = std::max(1.0, std::abs(r[3 + f]));
      for (unsigned a = 0; a < 3; ++a)
      {
        r[3 + a] = (r[3 + a] < 0.0 ? -s : s) * (a == f || k % 24 == 4 ? 1.0 : 0.5);
      }
    }
    // The slab walk's domain: f the largest component (swap if not).
    unsigned big = f;
    for (unsigned a = 0; a < 3; ++a)
    {
      if (std::abs(r[3 + a]) > std::abs(r[3 + big]))
      {
        big = a;
      }
    }
    std::swap(r[3 + big], r[3 + f]);
    if (r[3 + f] == 0.0)
    {
      continue;
    }
    if (kind == 1 || kind == 4)
    {
      // ending inside too: half way
      for (unsigned a = 0; a < 3; ++a)
      {
        r[3 + a] *= 0.5;
      }
    }
    rays.push_back(r);
  }
  return rays;
}

/** MakeRunningQ16's work items one after another. */
struct Serial
{
  template <typename TFunction>
  void
  operator()(SizeValueType n, TFunction && fn) const
  {
    for (SizeValueType k = 0; k < n; ++k)
    {
      fn(k);
    }
  }
};

/** The first `count` of the 16-bit values q as running sums
 * (detail::MakeRunningQ16 on one thread, in chunks of `chunkSize`), with the
 * zero lead element in front, as the filter's cache has. */
std::vector<std::uint16_t>
RunningCopy(const std::vector<std::uint16_t> & q, SizeValueType chunkSize, SizeValueType count)
{
  std::vector<std::uint16_t> running(count + 1, 0);
  std::copy(q.begin(), q.begin() + static_cast<std::ptrdiff_t>(count), running.begin() + 1);
  const bool made = detail::MakeRunningQ16(running.data() + 1, count, chunkSize, Serial{});
  EXPECT_TRUE(made);
  return running;
}

/** vol with its values read from running sums (RunningCopy of vol's values). */
detail::SiddonVolume<detail::RunningQ16>
AsRunning(const detail::SiddonVolume<std::uint16_t> & vol, const std::vector<std::uint16_t> & running)
{
  return { reinterpret_cast<const detail::RunningQ16 *>(running.data() + 1),
           vol.n,
           vol.stride,
           vol.nonEmpty,
           vol.grid,
           vol.B,
           vol.f,
           vol.columns };
}

template <typename T>
void
CompareWalks(unsigned f, unsigned B, unsigned seed)
{
  std::mt19937        rng(seed);
  const SizeValueType inner[3] = { 21, 17, 26 };
  const Grid<T>       g(inner, f, B, rng);
  const auto          rays = MakeRays(g.n, f, rng, 3000);
  // The slab walk skips by the columns of the dilated flags, as the filter
  // builds them; the voxel walk by the blocks' own flags.
  std::vector<unsigned char> dilated;
  detail::DilateBlockFlags(g.flags, g.grid, dilated);
  std::vector<std::int32_t> columns; // each column's non-empty blocks along f
  detail::BlockColumnRanges(dilated.data(), g.grid, f, columns);
  // Without skipping (every block flagged non-empty), the voxel walk with
  // it block by block, the slab walk by columns.
  const detail::SiddonVolume<T> all{ g.mu.data(), g.n, g.stride, g.allOnes.data(), g.grid, g.B, f, nullptr };
  const detail::SiddonVolume<T> blocks{ g.mu.data(), g.n, g.stride, g.flags.data(), g.grid, g.B, f, nullptr };
  const detail::SiddonVolume<T> byColumns{ g.mu.data(), g.n, g.stride, dilated.data(), g.grid, g.B, f, columns.data() };
  std::vector<std::uint16_t>    runningSums;
  if constexpr (std::is_same<T, std::uint16_t>::value)
  {
    runningSums = RunningCopy(g.mu, 1000, g.mu.size()); // a dozen chunks
  }
  int            nonZero = 0, compared = 0, slab = 0;
  const double * held = nullptr; // the ray before, for SiddonSlabWalkPair
  double         heldLa = 0.0, heldLb = 0.0, heldResult = 0.0;
  for (const auto & r : rays)
  {
    const double * v0 = r.data();
    const double * d = r.data() + 3;
    double         la, lb;
    if (!Clip(v0, d, g.n, &la, &lb))
    {
      continue;
    }
    ++compared;
    const double reference = detail::SiddonWithSkipping(v0, d, la, lb, all);
    const double plain = detail::SiddonSlabWalk(v0, d, la, lb, all);
    const double skipping = detail::SiddonWithSkipping(v0, d, la, lb, blocks);
    const double columnSkipping = detail::SiddonSlabWalk(v0, d, la, lb, byColumns);
    const double viaRay = detail::SiddonRay(v0, d, la, lb, byColumns);
    // Rounding only: a few ulps of the sum of the slabs' terms, which are at
    // most max(mu) (lb - la) in all.
    const double      maxMu = static_cast<double>(*std::max_element(g.mu.begin(), g.mu.end()));
    const double      tol = 1e-12 * (reference + maxMu * (lb - la));
    const std::string what = "ray (" + std::to_string(v0[0]) + "," + std::to_string(v0[1]) + "," +
                             std::to_string(v0[2]) + ") + l (" + std::to_string(d[0]) + "," + std::to_string(d[1]) +
                             "," + std::to_string(d[2]) + ")";
    ASSERT_NEAR(plain, reference, tol) << what;
    // Skipping changes no bit.
    ASSERT_EQ(std::memcmp(&reference, &skipping, sizeof(double)), 0) << what << ": " << reference << " " << skipping;
    ASSERT_EQ(std::memcmp(&plain, &columnSkipping, sizeof(double)), 0)
      << what << ": " << plain << " " << columnSkipping;
    // SiddonRay: the slab walk where it pays, else the voxel walk.
    const double chosen = detail::SlabWalkPays(d, f) ? plain : reference;
    ASSERT_EQ(std::memcmp(&chosen, &viaRay, sizeof(double)), 0) << what;
    // Two rays walked in turn: the same results.
    if (held)
    {
      double a, b;
      detail::SiddonSlabWalkPair(held, held + 3, heldLa, heldLb, v0, d, la, lb, byColumns, &a, &b);
      ASSERT_EQ(std::memcmp(&a, &heldResult, sizeof(double)), 0) << what << " (the first of a pair)";
      ASSERT_EQ(std::memcmp(&b, &columnSkipping, sizeof(double)), 0) << what << " (the second of a pair)";
      held = nullptr;
    }
    else
    {
      held = r.data();
      heldLa = la;
      heldLb = lb;
      heldResult = columnSkipping;
    }
    if constexpr (std::is_same<T, std::uint16_t>::value)
    {
      // The cache as running sums: the same integrals, bit for bit.
      const auto   running = AsRunning(byColumns, runningSums);
      const double runningSlab = detail::SiddonSlabWalk(v0, d, la, lb, running);
      const double runningVoxel = detail::SiddonWithSkipping(v0, d, la, lb, running);
      ASSERT_EQ(std::memcmp(&runningSlab, &columnSkipping, sizeof(double)), 0) << what << " (running sums)";
      ASSERT_EQ(std::memcmp(&runningVoxel, &skipping, sizeof(double)), 0) << what << " (running sums, voxel walk)";
      double a, b;
      detail::SiddonSlabWalkPair(v0, d, la, lb, v0, d, la, lb, running, &a, &b);
      ASSERT_EQ(std::memcmp(&a, &columnSkipping, sizeof(double)), 0) << what << " (running sums, in a pair)";
      ASSERT_EQ(std::memcmp(&b, &columnSkipping, sizeof(double)), 0) << what << " (running sums, in a pair)";
    }
    slab += detail::SlabWalkPays(d, f) ? 1 : 0;
    nonZero += reference > 0.0 ? 1 : 0;
  }
  EXPECT_GT(compared, 1000);
  EXPECT_GT(nonZero, compared / 8); // many rays meet the boxes
  EXPECT_GT(slab, compared / 8);    // both walks are chosen
  EXPECT_LT(slab, compared);
}
} // namespace

TEST(DRRRayTraversal, SlabWalkIsSiddon16Bit)
{
  for (unsigned f = 0; f < 3; ++f)
  {
    for (const unsigned B : { 1u, 3u, 4u, 8u })
    {
      SCOPED_TRACE("fast axis " + std::to_string(f) + ", block " + std::to_string(B));
      CompareWalks<std::uint16_t>(f, B, 17u + 5u * f + B);
    }
  }
}

TEST(DRRRayTraversal, SlabWalkIsSiddonFloat)
{
  for (unsigned f = 0; f < 3; ++f)
  {
    for (const unsigned B : { 1u, 4u, 8u })
    {
      SCOPED_TRACE("fast axis " + std::to_string(f) + ", block " + std::to_string(B));
      CompareWalks<float>(f, B, 101u + 7u * f + B);
    }
  }
}

TEST(DRRRayTraversal, SlabWalkFindsAThinWall)
{
  // One non-zero voxel plane across f: every ray along f through the grid
  // crosses it in exactly one slab; its integral is q times the slab's
  // length along the ray, 1 / |d[f]|.
  std::mt19937        rng(7u);
  const SizeValueType inner[3] = { 12, 12, 12 };
  for (unsigned f = 0; f < 3; ++f)
  {
    Grid<std::uint16_t> g(inner, f, 4, rng);
    std::fill(g.mu.begin(), g.mu.end(), std::uint16_t{ 0 });
    std::fill(g.flags.begin(), g.flags.end(), static_cast<unsigned char>(0));
    for (SizeValueType z = 1; z <= 12; ++z)
      for (SizeValueType y = 1; y <= 12; ++y)
      {
        OffsetValueType c[3];
        c[f] = 6;
        c[(f + 1) % 3] = static_cast<OffsetValueType>(y);
        c[(f + 2) % 3] = static_cast<OffsetValueType>(z);
        g.mu[c[0] * g.stride[0] + c[1] * g.stride[1] + c[2] * g.stride[2]] = 1000;
        g.flags[((c[2] / 4) * g.grid[1] + c[1] / 4) * g.grid[0] + c[0] / 4] = 1;
      }
    std::uniform_real_distribution<double> u(2.0, 12.0);
    for (int k = 0; k < 200; ++k)
    {
      double v0[3], d[3];
      for (unsigned a = 0; a < 3; ++a)
      {
        v0[a] = u(rng);
        d[a] = 0.3 * (u(rng) - 7.0);
      }
      v0[f] = k % 2 ? -5.0 : 19.0;
      d[f] = k % 2 ? 24.0 : -24.0;
      double la, lb;
      ASSERT_TRUE(Clip(v0, d, g.n, &la, &lb));
      const double                              expected = 1000.0 / 24.0;
      const detail::SiddonVolume<std::uint16_t> wall{ g.mu.data(), g.n, g.stride, g.flags.data(),
                                                      g.grid,      g.B, f,        nullptr };
      EXPECT_NEAR(detail::SiddonSlabWalk(v0, d, la, lb, wall), expected, 1e-10) << "fast axis " << f << ", ray " << k;
    }
  }
}

TEST(DRRRayTraversal, RunSumsArePlainSums)
{
  // Runs of random 16-bit values (the full range: the signed bias must undo
  // itself) at every offset near the buffer's start and end (there the masked
  // loads would read past it: the plain loop), added to one accumulator as a
  // ray adds its runs.
  std::mt19937                            rng(3u);
  std::uniform_int_distribution<unsigned> value(0, 65535);
  std::vector<std::uint16_t>              buffer(300);
  for (auto & v : buffer)
  {
    v = static_cast<std::uint16_t>(value(rng));
  }
  const std::uint16_t *          end = buffer.data() + buffer.size();
  detail::RunSums<std::uint16_t> all;
  std::uint64_t                  plainAll = 0;
  for (OffsetValueType start : { 0, 1, 7, 100, 250, 283, 290, 299 })
  {
    for (OffsetValueType n = 0; start + n <= static_cast<OffsetValueType>(buffer.size()) && n <= 50; ++n)
    {
      std::uint64_t plain = 0;
      for (OffsetValueType k = 0; k < n; ++k)
      {
        plain += buffer[start + k];
      }
      detail::RunSums<std::uint16_t> one;
      one.Add(buffer.data() + start, n, end);
      EXPECT_EQ(one.Total(), static_cast<double>(plain)) << "start " << start << ", n " << n;
      all.Add(buffer.data() + start, n, end);
      plainAll += plain;
    }
  }
  EXPECT_EQ(all.Total(), static_cast<double>(plainAll));
  detail::RunSums<std::uint16_t> whole;
  whole.Add(buffer.data(), 300, end);
  EXPECT_EQ(whole.Total(), static_cast<double>(std::accumulate(buffer.begin(), buffer.end(), std::uint64_t{ 0 })));
}

TEST(DRRRayTraversal, RunningSumsHoldTheValuesAndTheirRuns)
{
  // Values up to the largest allowed, so that the running sums wrap 2^16
  // often.
  std::mt19937                            rng(11u);
  std::uniform_int_distribution<unsigned> value(0, detail::RunningQ16MaxValue);
  std::vector<std::uint16_t>              q(11100);
  for (auto & v : q)
  {
    v = static_cast<std::uint16_t>(value(rng) % 3 == 0 ? detail::RunningQ16MaxValue : value(rng));
  }
  // The first 2000 at the bound: 16 of them sum to 65520, 17 would wrap.
  std::fill(q.begin(), q.begin() + 2000, detail::RunningQ16MaxValue);
  // Work items of 997 values (each starting off the SSE2 register's
  // grid), of 4096, and one for all.
  for (const SizeValueType chunk : { 997, 4096, 20000 })
  {
    SCOPED_TRACE("chunks of " + std::to_string(chunk));
    const auto                       running = RunningCopy(q, chunk, q.size());
    const detail::RunningQ16 * const s = reinterpret_cast<const detail::RunningQ16 *>(running.data() + 1);
    for (SizeValueType i = 0; i < q.size(); ++i)
    {
      ASSERT_EQ(detail::CacheValueAt(s, static_cast<OffsetValueType>(i)), static_cast<double>(q[i])) << "element " << i;
    }
    // Runs of every length up to 50 from several starts (more than 16: in
    // pieces), one at a time and into one sum.
    detail::RunSums<detail::RunningQ16> all;
    std::uint64_t                       plainAll = 0;
    for (OffsetValueType start : { 0, 1, 15, 16, 17, 5000, 11049 })
    {
      for (OffsetValueType n = 0; start + n <= static_cast<OffsetValueType>(q.size()) && n <= 50; ++n)
      {
        const std::uint64_t plain = std::accumulate(q.begin() + start, q.begin() + start + n, std::uint64_t{ 0 });
        detail::RunSums<detail::RunningQ16> one;
        one.Add(s + start, n, nullptr);
        EXPECT_EQ(one.Total(), static_cast<double>(plain)) << "start " << start << ", n " << n;
        all.Add(s + start, n, nullptr);
        plainAll += plain;
      }
    }
    EXPECT_EQ(all.Total(), static_cast<double>(plainAll));
    // Back to the values in place, also for a count that ends inside a
    // chunk and off the register's grid.
    for (const SizeValueType count : { q.size(), q.size() - 5 })
    {
      auto values = RunningCopy(q, chunk, count);
      detail::UndoRunningQ16(values.data() + 1, count, chunk, Serial{});
      EXPECT_TRUE(std::equal(values.begin() + 1, values.end(), q.begin())) << count << " values";
    }
  }
  // One value above the bound: refused, the values left as they were.
  std::vector<std::uint16_t> tooHigh = q;
  tooHigh[4321] = detail::RunningQ16MaxValue + 1;
  const std::vector<std::uint16_t> before = tooHigh;
  EXPECT_FALSE(detail::MakeRunningQ16(tooHigh.data(), tooHigh.size(), 997, Serial{}));
  EXPECT_EQ(tooHigh, before);
}
