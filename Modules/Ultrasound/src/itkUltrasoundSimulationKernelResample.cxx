/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkUltrasoundSimulationKernel.h"
#include "itkUltrasoundSimulationKernelInternal.h"

#include "itkSpineRegNumerics.h"

#include "itkMatrixOffsetTransformBase.h"

#include <algorithm>
#include <cmath>

namespace itk
{
namespace spinereg
{
using namespace ultrasound_kernel;

void
UltrasoundSimulationKernel::Resample(const TransformType * transform)
{
  const long  n0 = m_Size[0], n1 = m_Size[1], n2 = m_Size[2];
  const auto  ctSize = m_CT->GetBufferedRegion().GetSize();
  const long  cn[3] = { static_cast<long>(ctSize[0]), static_cast<long>(ctSize[1]), static_cast<long>(ctSize[2]) };
  const long  cst[3] = { 1, cn[0], cn[0] * cn[1] };
  const float chi[3] = { float(cn[0] - 1), float(cn[1] - 1), float(cn[2] - 1) };
  const long  ccell[3] = { cn[0] - 2, cn[1] - 2, cn[2] - 2 };
  double      ctm[9], ctinv[9];
  IndexToPhysicalMatrix(m_CT->GetDirection(), m_CT->GetSpacing(), ctm);
  Mat3Inverse(ctm, ctinv);
  ImageBase<3>::PointType ctOrigin;
  m_CT->TransformIndexToPhysicalPoint(m_CT->GetBufferedRegion().GetIndex(), ctOrigin);
  const float *   ct = m_CT->GetBufferPointer();
  float *         hu = m_HU.data();
  unsigned char * ov = m_Overlap.data();

  using LinearType = MatrixOffsetTransformBase<double, 3, 3>;
  const auto * linear = dynamic_cast<const LinearType *>(transform);
  double       c0[3], cm[9];
  if (linear)
  {
    double A[9];
    for (int i = 0; i < 3; ++i)
    {
      for (int j = 0; j < 3; ++j)
      {
        A[3 * i + j] = linear->GetMatrix()(i, j);
      }
    }
    const auto off = linear->GetOffset();
    double     t[3], v[3];
    Mat3Vec(A, m_Origin.GetDataPointer(), t);
    for (int i = 0; i < 3; ++i)
    {
      v[i] = t[i] + off[i] - ctOrigin[i];
    }
    Mat3Vec(ctinv, v, c0);
    double tmp[9];
    Mat3Mul(A, m_IndexToPhysical, tmp);
    Mat3Mul(ctinv, tmp, cm);
  }
  const double * gm = m_IndexToPhysical;
  const auto     org = m_Origin;
  // The AVX2 rows index the CT with 32-bit offsets.
  const bool simd = m_UseSIMD && SIMDAvailable() && double(cn[0]) * cn[1] * cn[2] < 2147483647.0;
  m_Threader->ParallelizeArray(
    0,
    static_cast<SizeValueType>(n1 * n2),
    [&](SizeValueType r) {
      const long lo = m_RowLo[r], hi = m_RowHi[r];
      if (lo >= hi)
      {
        return;
      }
      const long i1 = static_cast<long>(r) % n1, i2 = static_cast<long>(r) / n1;
      const long base = static_cast<long>(r) * n0;
      if (linear)
      {
        // Row start in double, then the row in float (exact enough: |error| << 1e-3 voxel).
        // Everything the loop reads is a local (the byte stores to the
        // overlap flags could alias the captured variables and force reloads).
        const double    cs0 = c0[0] + cm[1] * i1 + cm[2] * i2;
        const double    cs1 = c0[1] + cm[4] * i1 + cm[5] * i2;
        const double    cs2 = c0[2] + cm[7] * i1 + cm[8] * i2;
        const double    dx = cm[0], dy = cm[3], dz = cm[6];
        const float     lhi[3] = { chi[0], chi[1], chi[2] };
        const long      lcell[3] = { ccell[0], ccell[1], ccell[2] };
        const long      lst[3] = { cst[0], cst[1], cst[2] };
        const float *   lct = ct;
        float *         lhu = hu + base;
        unsigned char * lov = ov + base;
        // Prefetch the CT cache lines of the next row's samples while this one
        // is sampled: on a coarse grid every sample is several CT voxels from
        // the last, in four CT rows, and the crop does not fit in the cache.
        if (static_cast<long>(r) + 1 < n1 * n2)
        {
          const long   nlo = m_RowLo[r + 1], nhi = m_RowHi[r + 1];
          const long   j1 = static_cast<long>(r + 1) % n1, j2 = static_cast<long>(r + 1) / n1;
          const double ns0 = c0[0] + cm[1] * j1 + cm[2] * j2;
          const double ns1 = c0[1] + cm[4] * j1 + cm[5] * j2;
          const double ns2 = c0[2] + cm[7] * j1 + cm[8] * j2;
          // Samples at most 12 floats apart along x: one (or more) in every 16-float cache line.
          const long every = std::max(1L, static_cast<long>(12.0 / std::max(1e-3, std::abs(dx))));
          for (long i0 = nlo; i0 < nhi; i0 += every)
          {
            const long x = static_cast<long>(ns0 + dx * i0), y = static_cast<long>(ns1 + dy * i0),
                       z = static_cast<long>(ns2 + dz * i0);
            if (x >= 0 && y >= 0 && z >= 0 && x <= lcell[0] && y <= lcell[1] && z <= lcell[2])
            {
              const float * q = lct + x + y * lst[1] + z * lst[2];
              PrefetchCell(q, lst[1], lst[2]);
            }
          }
        }
#ifdef SPINEREG_US_AVX2
        if (simd)
        {
          ResampleRowArgs args{ lct, lst[1], lst[2], lhi, lcell, lst, { cs0, cs1, cs2 }, { dx, dy, dz }, lhu, lov };
          ResampleRowAVX2(args, lo, hi);
          return;
        }
#endif
        for (long i0 = lo; i0 < hi; ++i0)
        {
          bool        inside;
          const float x = static_cast<float>(cs0 + dx * i0);
          const float y = static_cast<float>(cs1 + dy * i0);
          const float z = static_cast<float>(cs2 + dz * i0);
          lhu[i0] = SampleTrilinear(lct, lhi, lcell, lst, x, y, z, inside);
          lov[i0] = inside ? 1 : 0;
        }
      }
      else
      {
        for (long i0 = lo; i0 < hi; ++i0)
        {
          TransformType::InputPointType x;
          for (int i = 0; i < 3; ++i)
          {
            x[i] = org[i] + gm[3 * i] * i0 + gm[3 * i + 1] * i1 + gm[3 * i + 2] * i2;
          }
          const auto y = transform->TransformPoint(x);
          double     v[3] = { y[0] - ctOrigin[0], y[1] - ctOrigin[1], y[2] - ctOrigin[2] };
          double     c[3];
          Mat3Vec(ctinv, v, c);
          bool inside;
          hu[base + i0] = SampleTrilinear(
            ct, chi, ccell, cst, static_cast<float>(c[0]), static_cast<float>(c[1]), static_cast<float>(c[2]), inside);
          ov[base + i0] = inside ? 1 : 0;
        }
      }
    },
    nullptr);
}
} // namespace spinereg
} // namespace itk
