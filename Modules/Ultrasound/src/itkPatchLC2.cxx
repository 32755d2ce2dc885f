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

} // namespace spinereg
} // namespace itk
