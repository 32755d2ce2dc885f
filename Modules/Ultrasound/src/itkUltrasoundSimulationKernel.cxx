/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkUltrasoundSimulationKernel.h"
#include "itkUltrasoundSimulationKernelInternal.h"

#include "itkSpineRegNumerics.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace itk
{
namespace spinereg
{
void
UltrasoundSimulationKernel::SetCT(const CTImageType * ct)
{
  m_CT = ct;
  m_Prepared = false;
}

void
UltrasoundSimulationKernel::SetGrid(const ImageBase<3>::SizeType &      size,
                                    const ImageBase<3>::PointType &     origin,
                                    const ImageBase<3>::SpacingType &   spacing,
                                    const ImageBase<3>::DirectionType & direction)
{
  m_Size = size;
  m_Origin = origin;
  m_Spacing = spacing;
  m_Direction = direction;
  m_Prepared = false;
}

void
UltrasoundSimulationKernel::SetGridFromImage(const ImageBase<3> * image)
{
  if (!image)
  {
    itkGenericExceptionMacro(<< "ultrasound simulation: the reference grid image is null");
  }
  const auto region = image->GetLargestPossibleRegion();
  // A region not starting at 0: shift the origin so that buffer index 0 is voxel 0.
  ImageBase<3>::PointType origin;
  image->TransformIndexToPhysicalPoint(region.GetIndex(), origin);
  SetGrid(region.GetSize(), origin, image->GetSpacing(), image->GetDirection());
}

void
UltrasoundSimulationKernel::SetProbe(const UltrasoundProbeGeometry & probe)
{
  m_Probe = probe;
  m_Prepared = false;
}

void
UltrasoundSimulationKernel::SetParameters(const UltrasoundSimulationParameters & parameters)
{
  m_Parameters = parameters;
  m_Prepared = false;
}

void
UltrasoundSimulationKernel::SetMask(const std::vector<unsigned char> * mask)
{
  m_UserMask = mask;
  m_Prepared = false;
}

void
UltrasoundSimulationKernel::SetMultiThreader(MultiThreaderBase * threader)
{
  m_Threader = threader;
}

bool
UltrasoundSimulationKernel::SIMDAvailable()
{
#ifdef SPINEREG_US_AVX2
  static const bool avx2 = __builtin_cpu_supports("avx2") != 0;
  return avx2;
#else
  return false;
#endif
}

void
UltrasoundSimulationKernel::Prepare()
{
  m_Prepared = false;
  if (!m_CT)
  {
    itkGenericExceptionMacro(<< "ultrasound simulation: no CT set");
  }
  const auto ctSize = m_CT->GetBufferedRegion().GetSize();
  for (unsigned d = 0; d < 3; ++d)
  {
    if (ctSize[d] < 2)
    {
      itkGenericExceptionMacro(<< "ultrasound simulation: the CT must have at least 2 voxels along every axis; size is "
                               << ctSize);
    }
    if (m_Size[d] < 1)
    {
      itkGenericExceptionMacro(<< "ultrasound simulation: the ultrasound grid is empty (size " << m_Size << ")");
    }
    if (!(m_Spacing[d] > 0.0) || !std::isfinite(m_Spacing[d]) || !(m_CT->GetSpacing()[d] > 0.0))
    {
      itkGenericExceptionMacro(<< "ultrasound simulation: non-positive spacing");
    }
  }
  m_Probe.Validate();
  if (!(m_Parameters.BoneGradientThreshold > 0.0) || !(m_Parameters.LogCompression > 0.0))
  {
    itkGenericExceptionMacro(<< "ultrasound simulation: tau and the log-compression constant must be positive");
  }
  IndexToPhysicalMatrix(m_Direction, m_Spacing, m_IndexToPhysical);
  if (!Mat3Inverse(m_IndexToPhysical, m_PhysicalToIndex))
  {
    itkGenericExceptionMacro(<< "ultrasound simulation: the ultrasound grid's direction matrix is singular");
  }
  double ctm[9], ctinv[9];
  IndexToPhysicalMatrix(m_CT->GetDirection(), m_CT->GetSpacing(), ctm);
  if (!Mat3Inverse(ctm, ctinv))
  {
    itkGenericExceptionMacro(<< "ultrasound simulation: the CT's direction matrix is singular");
  }
  for (int i = 0; i < 3; ++i)
  {
    for (int j = 0; j < 3; ++j)
    {
      m_GradientMatrix[3 * i + j] = m_PhysicalToIndex[3 * j + i];
    }
  }

  const long n0 = m_Size[0], n1 = m_Size[1], n2 = m_Size[2];
  m_NumberOfVoxels = static_cast<SizeValueType>(n0) * n1 * n2;
  if (m_UserMask && m_UserMask->size() != m_NumberOfVoxels)
  {
    itkGenericExceptionMacro(<< "ultrasound simulation: the mask has " << m_UserMask->size() << " voxels, the grid "
                             << m_NumberOfVoxels);
  }
  m_Mask.assign(m_NumberOfVoxels, 1);
  m_NumberOfMaskVoxels = 0;
  const bool fan = m_Probe.Type == UltrasoundProbeGeometry::ProbeType::Curvilinear;
  for (long i2 = 0; i2 < n2; ++i2)
  {
    for (long i1 = 0; i1 < n1; ++i1)
    {
      for (long i0 = 0; i0 < n0; ++i0)
      {
        const SizeValueType v = i0 + n0 * (i1 + n1 * i2);
        bool                in = !m_UserMask || (*m_UserMask)[v] != 0;
        if (in && fan)
        {
          Point<double, 3> x;
          for (int r = 0; r < 3; ++r)
          {
            x[r] = m_Origin[r] + m_IndexToPhysical[3 * r] * i0 + m_IndexToPhysical[3 * r + 1] * i1 +
                   m_IndexToPhysical[3 * r + 2] * i2;
          }
          in = m_Probe.IsInsideFieldOfView(x);
        }
        m_Mask[v] = in ? 1 : 0;
        m_NumberOfMaskVoxels += in ? 1 : 0;
      }
    }
  }
  if (m_NumberOfMaskVoxels == 0)
  {
    itkGenericExceptionMacro(<< "ultrasound simulation: the mask / field of view selects no voxel of the grid");
  }

  // Sweep axis: the grid axis along which the beam advances fastest (index units).
  Vector<double, 3> d = fan ? m_Probe.Axis : m_Probe.BeamDirection;
  d /= Norm3(d);
  double dI[3];
  Mat3Vec(m_PhysicalToIndex, d.GetDataPointer(), dI);
  m_SweepAxis = 0;
  for (unsigned j = 1; j < 3; ++j)
  {
    if (std::abs(dI[j]) > std::abs(dI[m_SweepAxis]))
    {
      m_SweepAxis = j;
    }
  }
  m_SweepSign = dI[m_SweepAxis] >= 0.0 ? 1 : -1;

  // Needed range of every grid row: mask voxels dilated by one (6-neighbourhood).
  const long        rows = n1 * n2;
  std::vector<long> first(rows, n0), last(rows, -1);
  for (long r = 0; r < rows; ++r)
  {
    const unsigned char * m = m_Mask.data() + r * n0;
    for (long i0 = 0; i0 < n0; ++i0)
    {
      if (m[i0])
      {
        first[r] = std::min(first[r], i0);
        last[r] = i0;
      }
    }
  }
  m_RowLo.assign(rows, 0);
  m_RowHi.assign(rows, 0);
  for (long i2 = 0; i2 < n2; ++i2)
  {
    for (long i1 = 0; i1 < n1; ++i1)
    {
      long lo = n0, hi = -1;
      for (long e2 = -1; e2 <= 1; ++e2)
      {
        for (long e1 = -1; e1 <= 1; ++e1)
        {
          if (e1 != 0 && e2 != 0)
          {
            continue;
          }
          const long j1 = i1 + e1, j2 = i2 + e2;
          if (j1 < 0 || j1 >= n1 || j2 < 0 || j2 >= n2)
          {
            continue;
          }
          const long r = j1 + n1 * j2;
          if (last[r] < 0)
          {
            continue;
          }
          const long margin = (e1 == 0 && e2 == 0) ? 1 : 0;
          lo = std::min(lo, first[r] - margin);
          hi = std::max(hi, last[r] + margin);
        }
      }
      const long r = i1 + n1 * i2;
      m_RowLo[r] = static_cast<int>(std::max(0L, lo));
      m_RowHi[r] = static_cast<int>(std::min(n0, hi + 1));
      if (hi < 0)
      {
        m_RowLo[r] = m_RowHi[r] = 0;
      }
    }
  }

  m_HU.assign(m_NumberOfVoxels, 0.0f);
  m_Overlap.assign(m_NumberOfVoxels, 0);
  const unsigned      k = m_SweepAxis;
  const unsigned      a = (k == 0) ? 1 : 0;
  const unsigned      b = (k == 2) ? 1 : 2;
  const SizeValueType sliceSize = static_cast<SizeValueType>(m_Size[a]) * m_Size[b];
  m_IPrev.assign(sliceSize, 1.0f);
  m_ICur.assign(sliceSize, 1.0f);
  m_OPrev.assign(sliceSize, 0.0f);
  m_OCur.assign(sliceSize, 0.0f);
  m_RowMoments.assign(m_Size[b], LC2Moments());

  // The march's precomputed mask handling: per voxel whether it and its six
  // neighbours all lie in the grid and in the mask (then the gradient is a plain
  // central difference, no per-neighbour mask test), and per marched row (slice
  // ks, row jb along axis a) the span [lo, hi) of its mask voxels (outside it
  // the beam is just reset, no per-voxel work).
  {
    const long ns[3] = { n0, n1, n2 };
    const long st[3] = { 1, n0, n0 * n1 };
    m_Interior.assign(m_NumberOfVoxels, 0);
    for (long i2 = 1; i2 + 1 < n2; ++i2)
    {
      for (long i1 = 1; i1 + 1 < n1; ++i1)
      {
        const SizeValueType   r = static_cast<SizeValueType>(n0) * (i1 + n1 * i2);
        const unsigned char * m = m_Mask.data() + r;
        unsigned char *       in = m_Interior.data() + r;
        for (long i0 = 1; i0 + 1 < n0; ++i0)
        {
          in[i0] = (m[i0] && m[i0 - 1] && m[i0 + 1] && m[i0 - st[1]] && m[i0 + st[1]] && m[i0 - st[2]] && m[i0 + st[2]])
                     ? 1
                     : 0;
        }
      }
    }
    const long na = ns[a], nb = ns[b], nk = ns[k];
    m_SpanLo.assign(static_cast<SizeValueType>(nk) * nb, 0);
    m_SpanHi.assign(static_cast<SizeValueType>(nk) * nb, 0);
    for (long jb = 0; jb < nb; ++jb)
    {
      for (long ks = 0; ks < nk; ++ks)
      {
        const unsigned char * m = m_Mask.data() + jb * st[b] + ks * st[k];
        long                  lo = na, hi = 0;
        for (long ja = 0; ja < na; ++ja)
        {
          if (m[ja * st[a]])
          {
            lo = std::min(lo, ja);
            hi = ja + 1;
          }
        }
        m_SpanLo[ks + nk * jb] = static_cast<int>(std::min(lo, hi));
        m_SpanHi[ks + nk * jb] = static_cast<int>(hi);
      }
    }
  }
  if (!m_Threader)
  {
    m_Threader = MultiThreaderBase::New();
  }
  m_Prepared = true;
}

SizeValueType
UltrasoundSimulationKernel::SampleCT(const TransformType * transform)
{
  if (!m_Prepared)
  {
    Prepare();
  }
  if (!transform)
  {
    itkGenericExceptionMacro(<< "ultrasound simulation: no transform set");
  }
  Resample(transform);
  // Only the sampled spans of the rows can hold mask voxels.
  SizeValueType       covered = 0;
  const SizeValueType rows = static_cast<SizeValueType>(m_Size[1]) * m_Size[2];
  for (SizeValueType r = 0; r < rows; ++r)
  {
    const SizeValueType base = r * m_Size[0];
    for (long i0 = m_RowLo[r]; i0 < m_RowHi[r]; ++i0)
    {
      covered += (m_Mask[base + i0] & m_Overlap[base + i0]) ? 1 : 0;
    }
  }
  return covered;
}

void
UltrasoundSimulationKernel::ComputeFieldOfViewTotals(const float * ultrasound,
                                                     double &      n,
                                                     double &      sumU,
                                                     double &      sumUU) const
{
  if (!m_Prepared || !ultrasound)
  {
    itkGenericExceptionMacro(<< "ultrasound simulation: ComputeFieldOfViewTotals needs Prepare() and the ultrasound");
  }
  n = sumU = sumUU = 0.0;
  for (SizeValueType v = 0; v < m_NumberOfVoxels; ++v)
  {
    if (m_Mask[v])
    {
      const double u = ultrasound[v];
      n += 1.0;
      sumU += u;
      sumUU += u * u;
    }
  }
}

void
UltrasoundSimulationKernel::Run(const TransformType * transform,
                                float *               reflection,
                                float *               mapped,
                                unsigned char *       label,
                                const float *         ultrasound,
                                LC2Moments *          moments)
{
  if (!m_Prepared)
  {
    Prepare();
  }
  if (!transform)
  {
    itkGenericExceptionMacro(<< "ultrasound simulation: no transform set");
  }
  Resample(transform);
  March(m_HU.data(), m_Overlap.data(), reflection, mapped, label, ultrasound, moments);
}

void
UltrasoundSimulationKernel::RunOnSampledCT(const float *         huOnGrid,
                                           const unsigned char * overlapOnGrid,
                                           float *               reflection,
                                           float *               mapped,
                                           unsigned char *       label,
                                           const float *         ultrasound,
                                           LC2Moments *          moments)
{
  if (!m_Prepared)
  {
    Prepare();
  }
  if (!huOnGrid || !overlapOnGrid)
  {
    itkGenericExceptionMacro(<< "ultrasound simulation: RunOnSampledCT needs the sampled CT and its overlap flags");
  }
  March(huOnGrid, overlapOnGrid, reflection, mapped, label, ultrasound, moments);
}

void
UltrasoundSimulationKernel::GetRowRange(SizeValueType row, int & lo, int & hi) const
{
  if (!m_Prepared || row >= m_RowLo.size())
  {
    itkGenericExceptionMacro(<< "ultrasound simulation: GetRowRange needs Prepare() and a row below "
                             << m_RowLo.size());
  }
  lo = m_RowLo[row];
  hi = m_RowHi[row];
}
} // namespace spinereg
} // namespace itk
