/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkPatchLC2.h"

#include "itkUltrasoundSimulationKernel.h"

#include <algorithm>
#include <cmath>
#include <type_traits>

namespace itk
{
namespace spinereg
{
namespace
{
constexpr unsigned kNumberOfChannels = 16;

/** Sum over the window [i - r, i + r] (clipped) of every line along one axis, in place. */
void
BoxFilterAxis(float * data, const long * n, unsigned axis, long r, MultiThreaderBase * threader)
{
  const long     st[3] = { 1, n[0], n[0] * n[1] };
  const unsigned a = axis == 0 ? 1 : 0;
  const unsigned b = axis == 2 ? 1 : 2;
  const long     len = n[axis];
  threader->ParallelizeArray(
    0,
    static_cast<SizeValueType>(n[a] * n[b]),
    [&](SizeValueType line) {
      const long                       ia = static_cast<long>(line) % n[a], ib = static_cast<long>(line) / n[a];
      float *                          q = data + ia * st[a] + ib * st[b];
      thread_local std::vector<double> prefix;
      prefix.assign(static_cast<size_t>(len + 1), 0.0);
      for (long i = 0; i < len; ++i)
      {
        prefix[i + 1] = prefix[i] + q[i * st[axis]];
      }
      for (long i = 0; i < len; ++i)
      {
        const long lo = std::max(0L, i - r), hi = std::min(len, i + r + 1);
        q[i * st[axis]] = static_cast<float>(prefix[hi] - prefix[lo]);
      }
    },
    nullptr);
}
} // namespace

double
ComputePatchLC2(const float *         u,
                const float *         p,
                const float *         r,
                const unsigned char * label,
                const long            size[3],
                float                 pShift,
                float                 uShift,
                long                  radius,
                long                  stride,
                double                uBone,
                MultiThreaderBase *   threader,
                std::vector<float> &  channels)
{
  const long          n[3] = { size[0], size[1], size[2] };
  const SizeValueType nv = static_cast<SizeValueType>(n[0]) * n[1] * n[2];
  channels.assign(kNumberOfChannels * nv, 0.0f);
  for (SizeValueType v = 0; v < nv; ++v)
  {
    const unsigned char c = label[v];
    if (c == UltrasoundOutside)
    {
      continue;
    }
    const float uv = u[v] - uShift;
    float *     ch = channels.data() + v;
    if (c == UltrasoundNormal)
    {
      const float pv = p[v] - pShift, rv = r[v];
      ch[0] = 1.0f;
      ch[nv] = pv;
      ch[2 * nv] = rv;
      ch[3 * nv] = pv * pv;
      ch[4 * nv] = pv * rv;
      ch[5 * nv] = rv * rv;
      ch[6 * nv] = uv;
      ch[7 * nv] = uv * pv;
      ch[8 * nv] = uv * rv;
      ch[9 * nv] = uv * uv;
    }
    else if (c == UltrasoundOccluded)
    {
      ch[10 * nv] = 1.0f;
      ch[11 * nv] = uv;
      ch[12 * nv] = uv * uv;
    }
    else
    {
      ch[13 * nv] = 1.0f;
      ch[14 * nv] = uv;
      ch[15 * nv] = uv * uv;
    }
  }
  for (unsigned c = 0; c < kNumberOfChannels; ++c)
  {
    for (unsigned axis = 0; axis < 3; ++axis)
    {
      BoxFilterAxis(channels.data() + c * nv, n, axis, radius, threader);
    }
  }
  const long          step = stride > 0 ? stride : std::max(1L, radius);
  const double        minCount = 0.5 * std::pow(2.0 * radius + 1.0, 3);
  const long          nz = (n[2] + step - 1) / step;
  std::vector<double> sw(nz, 0.0), swl(nz, 0.0);
  threader->ParallelizeArray(
    0,
    static_cast<SizeValueType>(nz),
    [&](SizeValueType zi) {
      const long k = static_cast<long>(zi) * step;
      for (long j = 0; j < n[1]; j += step)
      {
        for (long i = 0; i < n[0]; i += step)
        {
          const SizeValueType v = i + n[0] * (j + n[1] * k);
          const float *       ch = channels.data() + v;
          LC2Moments          m;
          m.N = ch[0];
          m.Sp = ch[nv];
          m.SR = ch[2 * nv];
          m.Spp = ch[3 * nv];
          m.SpR = ch[4 * nv];
          m.SRR = ch[5 * nv];
          m.SU = ch[6 * nv];
          m.SUp = ch[7 * nv];
          m.SUR = ch[8 * nv];
          m.SUU = ch[9 * nv];
          m.OccN = ch[10 * nv];
          m.OccSU = ch[11 * nv];
          m.OccSUU = ch[12 * nv];
          m.BoneN = ch[13 * nv];
          m.BoneSU = ch[14 * nv];
          m.BoneSUU = ch[15 * nv];
          if (m.GetTotalCount() < minCount)
          {
            continue;
          }
          const auto res = ComputeLC2FromMoments(m, uBone, 1e-6);
          if (!res.Valid)
          {
            continue;
          }
          const double w = std::sqrt(res.VarianceU);
          sw[zi] += w;
          swl[zi] += w * res.LC2;
        }
      }
    },
    nullptr);
  // Fixed-order reduction: the same value for any number of threads.
  double a = 0.0, b = 0.0;
  for (long z = 0; z < nz; ++z)
  {
    a += sw[z];
    b += swl[z];
  }
  return a > 0.0 ? b / a : 0.0;
}

namespace
{
/** Window sums of C channels decimated to a lattice, one axis at a time:
 * along `axis`, every line of `in` (C doubles per element, elements laid out
 * x fastest over `n`) becomes the sums over [t s - r, t s + r] (clipped) for
 * the L = (n[axis] - 1) / s + 1 lattice positions t. Lines run in parallel;
 * each output is one thread's fixed-order sum. With `lines` = {a0, a1, b0,
 * b1}, only the lines with their index along the first other axis in
 * [a0, a1) and along the second in [b0, b1) are made (each whole, so with
 * the same values), and `out` (already of the output's size) keeps the rest. */
void
DecimatedWindowSums(const double *        in,
                    const long            n[3],
                    unsigned              axis,
                    unsigned              channels,
                    long                  radius,
                    long                  stride,
                    std::vector<double> & out,
                    MultiThreaderBase *   threader,
                    const long *          lines = nullptr)
{
  const long len = n[axis];
  const long L = (len - 1) / stride + 1;
  long       m[3] = { n[0], n[1], n[2] };
  m[axis] = L;
  // Every element is written below: no need to clear the buffer first.
  out.resize(static_cast<size_t>(m[0]) * m[1] * m[2] * channels);
  const long     st[3] = { 1, n[0], n[0] * n[1] };
  const long     so[3] = { 1, m[0], m[0] * m[1] };
  const unsigned a = axis == 0 ? 1 : 0;
  const unsigned b = axis == 2 ? 1 : 2;
  const long     a0 = lines ? lines[0] : 0, na = lines ? lines[1] - lines[0] : n[a];
  const long     b0 = lines ? lines[2] : 0, nb = lines ? lines[3] - lines[2] : n[b];
  if (na <= 0 || nb <= 0)
  {
    return;
  }
  threader->ParallelizeArray(
    0,
    static_cast<SizeValueType>(na * nb),
    [&](SizeValueType line) {
      const long                       ia = a0 + static_cast<long>(line) % na, ib = b0 + static_cast<long>(line) / na;
      const double *                   q = in + (ia * st[a] + ib * st[b]) * channels;
      double *                         o = out.data() + (ia * so[a] + ib * so[b]) * channels;
      thread_local std::vector<double> prefix;
      prefix.resize(static_cast<size_t>(len + 1) * channels);
      std::fill(prefix.begin(), prefix.begin() + channels, 0.0);
      for (long i = 0; i < len; ++i)
      {
        const double * x = q + i * st[axis] * channels;
        double *       p0 = prefix.data() + i * channels;
        for (unsigned c = 0; c < channels; ++c)
        {
          p0[channels + c] = p0[c] + x[c];
        }
      }
      for (long t = 0; t < L; ++t)
      {
        const long lo = std::max(0L, t * stride - radius), hi = std::min(len, t * stride + radius + 1);
        double *   y = o + t * so[axis] * channels;
        for (unsigned c = 0; c < channels; ++c)
        {
          y[c] = prefix[hi * channels + c] - prefix[lo * channels + c];
        }
      }
    },
    nullptr);
}

/** Window sums (to the lattice) of per-voxel channels that `fill(v, out)` writes for each grid voxel. */
template <typename Fill>
void
LatticeSums(const long            n[3],
            unsigned              channels,
            long                  radius,
            long                  stride,
            Fill &&               fill,
            std::vector<double> & voxels,
            std::vector<double> & x,
            std::vector<double> & y,
            std::vector<double> & z,
            MultiThreaderBase *   threader)
{
  const SizeValueType nv = static_cast<SizeValueType>(n[0]) * n[1] * n[2];
  voxels.resize(nv * channels);
  threader->ParallelizeArray(
    0,
    static_cast<SizeValueType>(n[1] * n[2]),
    [&](SizeValueType row) {
      for (long i = 0; i < n[0]; ++i)
      {
        const SizeValueType v = static_cast<SizeValueType>(row) * n[0] + i;
        fill(v, voxels.data() + v * channels);
      }
    },
    nullptr);
  DecimatedWindowSums(voxels.data(), n, 0, channels, radius, stride, x, threader);
  const long n1[3] = { (n[0] - 1) / stride + 1, n[1], n[2] };
  DecimatedWindowSums(x.data(), n1, 1, channels, radius, stride, y, threader);
  const long n2[3] = { n1[0], (n[1] - 1) / stride + 1, n[2] };
  DecimatedWindowSums(y.data(), n2, 2, channels, radius, stride, z, threader);
}
} // namespace

void
IntensityGradientPatchLC2::Prepare(const long                         size[3],
                                   const double                       gradientMatrix[9],
                                   const std::vector<float> &         u,
                                   const std::vector<unsigned char> & mask,
                                   long                               radius,
                                   long                               stride)
{
  const SizeValueType nv = static_cast<SizeValueType>(size[0]) * size[1] * size[2];
  if (radius < 1 || u.size() != nv || mask.size() != nv || size[0] < 1 || size[1] < 1 || size[2] < 1)
  {
    itkGenericExceptionMacro(<< "intensity-gradient patch LC2: inconsistent grid, buffers or patch radius " << radius);
  }
  for (unsigned d = 0; d < 3; ++d)
  {
    m_Size[d] = size[d];
  }
  std::copy(gradientMatrix, gradientMatrix + 9, m_Gradient);
  m_Radius = radius;
  m_Stride = stride > 0 ? stride : radius;
  for (unsigned d = 0; d < 3; ++d)
  {
    m_Lattice[d] = (m_Size[d] - 1) / m_Stride + 1;
  }
  m_U = u;
  m_Mask = mask;
  m_RowLo.assign(static_cast<size_t>(m_Size[1]) * m_Size[2], 0);
  m_RowHi.assign(static_cast<size_t>(m_Size[1]) * m_Size[2], 0);
  for (size_t row = 0; row < m_RowLo.size(); ++row)
  {
    int lo = static_cast<int>(m_Size[0]), hi = 0;
    for (long i0 = 0; i0 < m_Size[0]; ++i0)
    {
      if (m_Mask[row * m_Size[0] + i0])
      {
        lo = std::min(lo, static_cast<int>(i0));
        hi = static_cast<int>(i0) + 1;
      }
    }
    m_RowLo[row] = std::min(lo, hi);
    m_RowHi[row] = hi;
  }
  // The fixed part: per patch the count and the sums of U and U^2 over its field-of-view voxels.
  auto                threader = MultiThreaderBase::New();
  std::vector<double> voxels, x, y, z;
  LatticeSums(
    m_Size,
    3,
    m_Radius,
    m_Stride,
    [this](SizeValueType v, double * c) {
      const double in = m_Mask[v] ? 1.0 : 0.0, uv = in * m_U[v];
      c[0] = in;
      c[1] = uv;
      c[2] = uv * m_U[v];
    },
    voxels,
    x,
    y,
    z,
    threader);
  m_Patches.clear();
  m_WeightSum = 0.0;
  const double window = std::pow(2.0 * m_Radius + 1.0, 3);
  const size_t cells = static_cast<size_t>(m_Lattice[0]) * m_Lattice[1] * m_Lattice[2];
  // Var U of the whole field of view: a patch whose variance is a tiny fraction of it is constant.
  double n = 0.0, su = 0.0, suu = 0.0;
  for (SizeValueType v = 0; v < nv; ++v)
  {
    if (m_Mask[v])
    {
      n += 1.0;
      su += m_U[v];
      suu += double(m_U[v]) * m_U[v];
    }
  }
  const double globalVar = n > 0.0 ? std::max(0.0, suu / n - (su / n) * (su / n)) : 0.0;
  for (size_t cell = 0; cell < cells; ++cell)
  {
    const double * c = z.data() + 3 * cell;
    if (c[0] < 0.5 * window)
    {
      continue;
    }
    const double var = std::max(0.0, c[2] / c[0] - (c[1] / c[0]) * (c[1] / c[0]));
    if (!(var > 1e-6 * globalVar) || !(globalVar > 0.0))
    {
      continue;
    }
    Patch p;
    p.Cell = cell;
    p.N = c[0];
    p.SU = c[1];
    p.SUU = c[2];
    p.Weight = std::sqrt(var);
    m_Patches.push_back(p);
    m_WeightSum += p.Weight;
  }
  if (m_Patches.empty())
  {
    itkGenericExceptionMacro(<< "intensity-gradient patch LC2: no patch of " << 2 * m_Radius + 1
                             << "^3 voxels lies at least half in the field of view with a non-constant ultrasound");
  }
  // The features are set anew after each Prepare (SetGradientFeatures): no echo until then.
  m_EchoOffsets.clear();
  UpdateSpans();
}

void
IntensityGradientPatchLC2::LatticeCentre(size_t cell, long centre[3]) const
{
  centre[0] = static_cast<long>(cell % m_Lattice[0]) * m_Stride;
  centre[1] = static_cast<long>((cell / m_Lattice[0]) % m_Lattice[1]) * m_Stride;
  centre[2] = static_cast<long>(cell / (static_cast<size_t>(m_Lattice[0]) * m_Lattice[1])) * m_Stride;
}

void
IntensityGradientPatchLC2::UpdateSpans()
{
  // The patches, the spans or the features change: the base of EvaluateChange is gone.
  m_Base = ChangeBase();
  const long   n0 = m_Size[0], n1 = m_Size[1], n2 = m_Size[2];
  const size_t rows = static_cast<size_t>(n1) * n2;
  m_UseLo.assign(rows, static_cast<int>(n0));
  m_UseHi.assign(rows, 0);
  // The windows of the patches (on the lattice: centre t * stride, half-width r), clipped to each row's field of view.
  for (const auto & p : m_Patches)
  {
    long c[3];
    LatticeCentre(p.Cell, c);
    const long c0 = c[0], c1 = c[1], c2 = c[2];
    for (long i2 = std::max(0L, c2 - m_Radius); i2 <= std::min(n2 - 1, c2 + m_Radius); ++i2)
    {
      for (long i1 = std::max(0L, c1 - m_Radius); i1 <= std::min(n1 - 1, c1 + m_Radius); ++i1)
      {
        const size_t row = static_cast<size_t>(i1 + n1 * i2);
        const int    lo = std::max(m_RowLo[row], static_cast<int>(std::max(0L, c0 - m_Radius)));
        const int    hi = std::min(m_RowHi[row], static_cast<int>(std::min(n0, c0 + m_Radius + 1)));
        if (lo < hi)
        {
          m_UseLo[row] = std::min(m_UseLo[row], lo);
          m_UseHi[row] = std::max(m_UseHi[row], hi);
        }
      }
    }
  }
  // The echo feature at a used voxel reads the voxels one to EchoOffsets steps above it.
  m_AlongLo.assign(rows, static_cast<int>(n0));
  m_AlongHi.assign(rows, 0);
  for (const auto & o : m_EchoOffsets)
  {
    for (long i2 = 0; i2 < n2; ++i2)
    {
      for (long i1 = 0; i1 < n1; ++i1)
      {
        const size_t row = static_cast<size_t>(i1 + n1 * i2);
        const long   j1 = i1 - o[1], j2 = i2 - o[2];
        if (m_UseLo[row] >= m_UseHi[row] || j1 < 0 || j1 >= n1 || j2 < 0 || j2 >= n2)
        {
          continue;
        }
        const size_t src = static_cast<size_t>(j1 + n1 * j2);
        const int    lo = std::max(m_RowLo[src], static_cast<int>(std::max(0L, m_UseLo[row] - o[0])));
        const int    hi = std::min(m_RowHi[src], static_cast<int>(std::min(n0, m_UseHi[row] - o[0])));
        if (lo < hi)
        {
          m_AlongLo[src] = std::min(m_AlongLo[src], lo);
          m_AlongHi[src] = std::max(m_AlongHi[src], hi);
        }
      }
    }
  }
}

void
IntensityGradientPatchLC2::SetGradientFeatures(GradientFeatures features, const double beam[3], double echoDepth)
{
  if (m_Patches.empty())
  {
    itkGenericExceptionMacro(<< "intensity-gradient patch LC2: SetGradientFeatures needs Prepare() first");
  }
  if (!(echoDepth >= 0.0) || !std::isfinite(echoDepth))
  {
    itkGenericExceptionMacro(<< "intensity-gradient patch LC2: the bone echo depth must be finite and >= 0, not "
                             << echoDepth);
  }
  m_Features = features;
  std::copy(beam, beam + 3, m_Beam);
  m_EchoOffsets.clear();
  m_GradientFeatures.clear();
  if (echoDepth > 0.0)
  {
    // The beam in index space (M^-1 d = G^T d, voxels per mm); one step is a
    // voxel along its dominant axis.
    double di[3], largest = 0.0;
    for (unsigned j = 0; j < 3; ++j)
    {
      di[j] = m_Gradient[j] * beam[0] + m_Gradient[3 + j] * beam[1] + m_Gradient[6 + j] * beam[2];
      largest = std::max(largest, std::abs(di[j]));
    }
    if (!(largest > 0.0))
    {
      itkGenericExceptionMacro(<< "intensity-gradient patch LC2: the beam direction is zero");
    }
    const double step = 1.0 / largest;
    const long   steps = std::max(1L, std::lround(echoDepth / step));
    for (long k = 1; k <= steps; ++k)
    {
      m_EchoOffsets.push_back(
        { std::lround(k * step * di[0]), std::lround(k * step * di[1]), std::lround(k * step * di[2]) });
    }
  }
  UpdateSpans();
}

size_t
IntensityGradientPatchLC2::RestrictPatches(const std::vector<unsigned char> & centres)
{
  const SizeValueType nv = static_cast<SizeValueType>(m_Size[0]) * m_Size[1] * m_Size[2];
  if (m_Patches.empty() || centres.size() != nv)
  {
    itkGenericExceptionMacro(<< "intensity-gradient patch LC2: RestrictPatches needs Prepare() and one flag per voxel");
  }
  std::vector<Patch> kept;
  double             weights = 0.0;
  for (const auto & p : m_Patches)
  {
    // The patch's centre voxel.
    long c[3];
    LatticeCentre(p.Cell, c);
    const long i0 = std::min(c[0], m_Size[0] - 1), i1 = std::min(c[1], m_Size[1] - 1),
               i2 = std::min(c[2], m_Size[2] - 1);
    if (centres[static_cast<size_t>(i0 + m_Size[0] * (i1 + m_Size[1] * i2))])
    {
      kept.push_back(p);
      weights += p.Weight;
    }
  }
  if (kept.empty())
  {
    itkGenericExceptionMacro(<< "intensity-gradient patch LC2: no patch is centred in the region it is restricted to");
  }
  m_Patches = std::move(kept);
  m_WeightSum = weights;
  UpdateSpans();
  return m_Patches.size();
}

double
IntensityGradientPatchLC2::Evaluate(const float * hu, MultiThreaderBase * threader) const
{
  const double value = Run(hu, nullptr, threader);
  m_Base.WorkingIsBase = false;
  return value;
}

double
IntensityGradientPatchLC2::EvaluateAndKeep(const float * hu, MultiThreaderBase * threader) const
{
  m_Base.Valid = false;
  const double value = Run(hu, nullptr, threader);
  m_Base.SumX = m_SumX;
  m_Base.SumY = m_SumY;
  m_Base.Features = m_GradientFeatures;
  m_Base.Value = value;
  m_Base.Valid = true;
  m_Base.WorkingIsBase = true;
  return value;
}

double
IntensityGradientPatchLC2::EvaluateChange(const float * hu, const long changed[6], MultiThreaderBase * threader) const
{
  if (!m_Base.Valid)
  {
    itkGenericExceptionMacro(<< "intensity-gradient patch LC2: EvaluateChange needs EvaluateAndKeep() first");
  }
  if (!changed)
  {
    itkGenericExceptionMacro(<< "intensity-gradient patch LC2: EvaluateChange needs the box of the changed voxels");
  }
  if (!m_Base.WorkingIsBase)
  {
    // Evaluate() has run since: its buffers are not the base's.
    m_SumX = m_Base.SumX;
    m_SumY = m_Base.SumY;
    m_GradientFeatures = m_Base.Features;
    m_Base.WorkingIsBase = true;
  }
  return Run(hu, changed, threader);
}

double
IntensityGradientPatchLC2::Run(const float * hu, const long * changed, MultiThreaderBase * threader) const
{
  if (m_Patches.empty() || !hu)
  {
    itkGenericExceptionMacro(<< "intensity-gradient patch LC2: Prepare() first, and a sampled CT");
  }
  const long     n0 = m_Size[0], n1 = m_Size[1], n2 = m_Size[2];
  const long     st[3] = { 1, n0, n0 * n1 };
  const long     ns[3] = { n0, n1, n2 };
  const double * G = m_Gradient;
  const double   d0 = m_Beam[0], d1 = m_Beam[1], d2 = m_Beam[2];
  // The physical gradient of HU at a field-of-view voxel: central differences,
  // one-sided at the grid's faces (the field of view dilated by one voxel is
  // sampled, so every neighbour inside the grid is valid).
  auto gradient = [&](SizeValueType v, long i0, long i1, long i2, bool interiorRow, double g[3]) {
    double gI[3];
    if (interiorRow && i0 > 0 && i0 + 1 < n0)
    {
      gI[0] = 0.5 * (double(hu[v + 1]) - double(hu[v - 1]));
      gI[1] = 0.5 * (double(hu[v + st[1]]) - double(hu[v - st[1]]));
      gI[2] = 0.5 * (double(hu[v + st[2]]) - double(hu[v - st[2]]));
    }
    else
    {
      const long i[3] = { i0, i1, i2 };
      for (unsigned d = 0; d < 3; ++d)
      {
        const long   dn = i[d] > 0 ? st[d] : 0, up = i[d] + 1 < ns[d] ? st[d] : 0;
        const double h = (dn && up) ? 0.5 : ((dn || up) ? 1.0 : 0.0);
        gI[d] = h * (double(hu[v + up]) - double(hu[v - dn]));
      }
    }
    g[0] = G[0] * gI[0] + G[1] * gI[1] + G[2] * gI[2];
    g[1] = G[3] * gI[0] + G[4] * gI[1] + G[5] * gI[2];
    g[2] = G[6] * gI[0] + G[7] * gI[1] + G[8] * gI[2];
  };
  // The echo feature: the beam-facing gradient at the voxels above (nearer
  // the probe) within EchoDepth, one voxel step along the beam apart.
  const bool echo = !m_EchoOffsets.empty();
  // What is made: everything, or, for a change of HU inside `changed`, the
  // gradient features within one voxel of it (f), the x rows of the voxels
  // whose channels those reach (r: the echo feature reads them EchoOffsets
  // away) and the y lines of r's z slices; the rest is the base's. (A running
  // sum's window sums all change in their last bits when one voxel of the
  // line does, so each line is made whole, and the z lines and the patches,
  // which are cheap, always.)
  long fLo[3] = { 0, 0, 0 }, fHi[3] = { n0, n1, n2 }, rLo[3] = { 0, 0, 0 }, rHi[3] = { n0, n1, n2 };
  if (changed)
  {
    bool empty = false;
    for (unsigned d = 0; d < 3; ++d)
    {
      fLo[d] = std::max(0L, changed[d] - 1);
      fHi[d] = std::min(ns[d], changed[3 + d] + 1);
      empty = empty || changed[d] >= changed[3 + d] || fLo[d] >= fHi[d];
    }
    if (empty)
    {
      return m_Base.Value;
    }
    for (unsigned d = 0; d < 3; ++d)
    {
      rLo[d] = fLo[d];
      rHi[d] = fHi[d];
      for (const auto & o : m_EchoOffsets)
      {
        rLo[d] = std::min(rLo[d], fLo[d] + o[d]);
        rHi[d] = std::max(rHi[d], fHi[d] + o[d]);
      }
      rLo[d] = std::max(0L, rLo[d]);
      rHi[d] = std::min(ns[d], rHi[d]);
    }
  }
  if (echo)
  {
    if (m_GradientFeatures.size() != 2 * static_cast<size_t>(n0) * n1 * n2)
    {
      // Per voxel |grad HU| and the beam-facing gradient; outside the field of view: stays 0.
      m_GradientFeatures.assign(2 * static_cast<size_t>(n0) * n1 * n2, 0.0f);
    }
    const long w1 = fHi[1] - fLo[1];
    threader->ParallelizeArray(
      0,
      static_cast<SizeValueType>(w1 * (fHi[2] - fLo[2])),
      [&](SizeValueType k) {
        const long i1 = fLo[1] + static_cast<long>(k) % w1, i2 = fLo[2] + static_cast<long>(k) / w1;
        const auto row = static_cast<SizeValueType>(i1 + n1 * i2);
        const bool interiorRow = i1 > 0 && i1 + 1 < n1 && i2 > 0 && i2 + 1 < n2;
        // Where the echo feature reads, and where the row pass below needs the features.
        const long lo = std::max<long>(fLo[0], std::min(m_AlongLo[row], m_UseLo[row]));
        const long hi = std::min<long>(fHi[0], std::max(m_AlongHi[row], m_UseHi[row]));
        for (long i0 = lo; i0 < hi; ++i0)
        {
          const SizeValueType v = static_cast<SizeValueType>(row) * n0 + i0;
          if (m_Mask[v])
          {
            double g[3];
            gradient(v, i0, i1, i2, interiorRow, g);
            m_GradientFeatures[2 * v] = static_cast<float>(std::sqrt(g[0] * g[0] + g[1] * g[1] + g[2] * g[2]));
            m_GradientFeatures[2 * v + 1] = static_cast<float>(std::max(0.0, d0 * g[0] + d1 * g[1] + d2 * g[2]));
          }
        }
      },
      nullptr);
  }
  // Features per voxel: HU, then |grad HU| and/or the gradient along the beam
  // (clamped at 0: surfaces facing the probe), then the echo feature;
  // channels: their sums, their products and their products with U, made row
  // by row and summed along x to the lattice at once (no per-voxel channel
  // buffer); then the window sums along y and z.
  const unsigned K = (m_Features == GradientFeatures::MagnitudeAndBeam ? 3u : 2u) + (echo ? 1u : 0u);
  const unsigned C = K + K * (K + 1) / 2 + K;
  const long     L0 = m_Lattice[0];
  const long     r = m_Radius, s = m_Stride;
  const long     echoSteps = static_cast<long>(m_EchoOffsets.size());
  // Rows that no patch's window reaches are not written: their sums stay the
  // zeros of the first allocation or sums of voxels outside every patch (the
  // buffer only changes size with K).
  if (m_SumX.size() != static_cast<size_t>(L0) * n1 * n2 * C)
  {
    m_SumX.assign(static_cast<size_t>(L0) * n1 * n2 * C, 0.0);
  }
  // The row pass with the number of features known at compile time (2 to 4).
  const long rows1 = rHi[1] - rLo[1];
  auto       rowPass = [&](auto features) {
    constexpr unsigned K = decltype(features)::value;
    constexpr unsigned C = K + K * (K + 1) / 2 + K;
    threader->ParallelizeArray(
      0,
      static_cast<SizeValueType>(rows1 * (rHi[2] - rLo[2])),
      [&](SizeValueType k) {
        const auto row = static_cast<SizeValueType>(rLo[1] + static_cast<long>(k) % rows1 +
                                                    n1 * (rLo[2] + static_cast<long>(k) / rows1));
        // Only the voxels some patch's window holds (a row no window reaches keeps zeros or
        // sums no patch reads).
        const int lo = m_UseLo[row], hi = m_UseHi[row];
        if (lo >= hi)
        {
          return;
        }
        const long                       i1 = static_cast<long>(row) % n1, i2 = static_cast<long>(row) / n1;
        const bool                       interiorRow = i1 > 0 && i1 + 1 < n1 && i2 > 0 && i2 + 1 < n2;
        const SizeValueType              base = static_cast<SizeValueType>(row) * n0;
        thread_local std::vector<double> prefix;
        prefix.resize(static_cast<size_t>(n0 + 1) * C);
        std::fill(prefix.begin() + static_cast<long>(lo) * C, prefix.begin() + static_cast<long>(lo + 1) * C, 0.0);
        for (long i0 = lo; i0 < hi; ++i0)
        {
          const SizeValueType v = base + i0;
          double *            p1 = prefix.data() + (i0 + 1) * C;
          const double *      p0 = p1 - C;
          if (!m_Mask[v])
          {
            for (unsigned c = 0; c < C; ++c)
            {
              p1[c] = p0[c];
            }
            continue;
          }
          double magnitude, along;
          if (echo)
          {
            magnitude = m_GradientFeatures[2 * v];
            along = m_GradientFeatures[2 * v + 1];
          }
          else
          {
            double g[3];
            gradient(v, i0, i1, i2, interiorRow, g);
            magnitude = std::sqrt(g[0] * g[0] + g[1] * g[1] + g[2] * g[2]);
            along = std::max(0.0, d0 * g[0] + d1 * g[1] + d2 * g[2]);
          }
          double f[4] = { hu[v], magnitude, along, 0.0 };
          if (m_Features == GradientFeatures::Beam)
          {
            f[1] = along;
          }
          if (echo)
          {
            double tail = 0.0;
            for (long k = 0; k < echoSteps; ++k)
            {
              const long * o = m_EchoOffsets[k].data();
              const long   j0 = i0 - o[0], j1 = i1 - o[1], j2 = i2 - o[2];
              if (j0 >= 0 && j0 < n0 && j1 >= 0 && j1 < n1 && j2 >= 0 && j2 < n2)
              {
                tail += m_GradientFeatures[2 * static_cast<SizeValueType>(j0 + n0 * (j1 + n1 * j2)) + 1];
              }
            }
            f[K - 1] = tail;
          }
          const double uv = m_U[v];
          unsigned     c = 0;
          for (unsigned k = 0; k < K; ++k, ++c)
          {
            p1[c] = p0[c] + f[k];
          }
          for (unsigned k = 0; k < K; ++k)
          {
            for (unsigned l = k; l < K; ++l, ++c)
            {
              p1[c] = p0[c] + f[k] * f[l];
            }
          }
          for (unsigned k = 0; k < K; ++k, ++c)
          {
            p1[c] = p0[c] + uv * f[k];
          }
        }
        // Outside [lo, hi) the row holds no field-of-view voxel: clip each window to it.
        double * out = m_SumX.data() + (static_cast<size_t>(row) * L0) * C;
        for (long t = 0; t < L0; ++t)
        {
          const long a = std::min<long>(std::max<long>(t * s - r, lo), hi);
          const long b = std::min<long>(std::max<long>(t * s + r + 1, lo), hi);
          for (unsigned c = 0; c < C; ++c)
          {
            out[t * C + c] = a < b ? prefix[b * C + c] - prefix[a * C + c] : 0.0;
          }
        }
      },
      nullptr);
  };
  if (K == 4)
  {
    rowPass(std::integral_constant<unsigned, 4>());
  }
  else if (K == 3)
  {
    rowPass(std::integral_constant<unsigned, 3>());
  }
  else
  {
    rowPass(std::integral_constant<unsigned, 2>());
  }
  const long nx[3] = { L0, n1, n2 };
  const long yLines[4] = { 0, L0, rLo[2], rHi[2] };
  DecimatedWindowSums(m_SumX.data(), nx, 1, C, r, s, m_SumY, threader, changed ? yLines : nullptr);
  const long ny[3] = { L0, m_Lattice[1], n2 };
  DecimatedWindowSums(m_SumY.data(), ny, 2, C, r, s, m_SumZ, threader);
  // Per patch: the centred least-squares fit of U on the features plus a
  // constant (Jacobi-scaled normal equations, Cholesky; a feature constant
  // over the patch drops out).
  double acc = 0.0;
  for (const auto & p : m_Patches)
  {
    const double * sm = m_SumZ.data() + C * p.Cell;
    const double   N = p.N, mU = p.SU / N;
    const double   ssU = std::max(0.0, p.SUU - N * mU * mU);
    if (!(ssU > 0.0))
    {
      continue;
    }
    double   mean[4], A[4][4], raw[4], bvec[4], scale[4];
    unsigned c = K;
    for (unsigned k = 0; k < K; ++k)
    {
      mean[k] = sm[k] / N;
    }
    for (unsigned k = 0; k < K; ++k)
    {
      for (unsigned l = k; l < K; ++l, ++c)
      {
        A[k][l] = A[l][k] = sm[c] - N * mean[k] * mean[l];
        if (l == k)
        {
          raw[k] = sm[c];
        }
      }
    }
    for (unsigned k = 0; k < K; ++k, ++c)
    {
      bvec[k] = sm[c] - N * mU * mean[k];
    }
    for (unsigned k = 0; k < K; ++k)
    {
      // A feature (numerically) constant over the patch explains nothing: it drops out.
      scale[k] = A[k][k] > 1e-10 * raw[k] && A[k][k] > 0.0 ? 1.0 / std::sqrt(A[k][k]) : 0.0;
    }
    // Scaled system S A S y = S b (unit diagonal where a feature varies); a
    // tiny ridge keeps collinear features solvable.
    double L[4][4] = {}, y[4] = {};
    for (unsigned k = 0; k < K; ++k)
    {
      for (unsigned l = 0; l <= k; ++l)
      {
        double v = scale[k] * A[k][l] * scale[l] + (k == l ? 1e-9 + (scale[k] == 0.0 ? 1.0 : 0.0) : 0.0);
        for (unsigned m = 0; m < l; ++m)
        {
          v -= L[k][m] * L[l][m];
        }
        L[k][l] = k == l ? std::sqrt(std::max(v, 1e-12)) : v / L[l][l];
      }
    }
    double explained = 0.0;
    for (unsigned k = 0; k < K; ++k)
    {
      double v = scale[k] * bvec[k];
      for (unsigned m = 0; m < k; ++m)
      {
        v -= L[k][m] * y[m];
      }
      y[k] = v / L[k][k];
      explained += y[k] * y[k]; // b^T A^-1 b = |L^-1 b|^2
    }
    const double lc2 = std::min(1.0, std::max(0.0, explained / ssU));
    acc += p.Weight * lc2;
  }
  if (changed)
  {
    RestoreBase(rLo, rHi, fLo, fHi, C);
  }
  return acc / m_WeightSum;
}

void
IntensityGradientPatchLC2::RestoreBase(const long rLo[3],
                                       const long rHi[3],
                                       const long fLo[3],
                                       const long fHi[3],
                                       unsigned   C) const
{
  const long n0 = m_Size[0], n1 = m_Size[1], L0 = m_Lattice[0], L1 = m_Lattice[1];
  auto       copy = [](const auto & from, auto & to, size_t at, size_t count) {
    std::copy(from.begin() + static_cast<long>(at), from.begin() + static_cast<long>(at + count), to.begin() + at);
  };
  // The row sums of the rows made, the y lines of the z slices made (whole
  // slices), and the gradient features made.
  for (long i2 = rLo[2]; i2 < rHi[2]; ++i2)
  {
    copy(m_Base.SumX,
         m_SumX,
         (static_cast<size_t>(rLo[1] + n1 * i2) * L0) * C,
         static_cast<size_t>(rHi[1] - rLo[1]) * L0 * C);
  }
  copy(m_Base.SumY,
       m_SumY,
       static_cast<size_t>(L0) * L1 * rLo[2] * C,
       static_cast<size_t>(L0) * L1 * (rHi[2] - rLo[2]) * C);
  if (!m_EchoOffsets.empty())
  {
    for (long i2 = fLo[2]; i2 < fHi[2]; ++i2)
    {
      for (long i1 = fLo[1]; i1 < fHi[1]; ++i1)
      {
        copy(m_Base.Features,
             m_GradientFeatures,
             2 * static_cast<size_t>(fLo[0] + n0 * (i1 + n1 * i2)),
             2 * static_cast<size_t>(fHi[0] - fLo[0]));
      }
    }
  }
}

} // namespace spinereg
} // namespace itk
