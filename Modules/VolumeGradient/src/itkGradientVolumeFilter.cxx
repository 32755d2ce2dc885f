/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkGradientVolumeFilter.h"
#include "itkMultiThreaderBase.h"
#include "itkSpineRegIO.h"
#include "itkSpineRegLabelUtilities.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace itk
{
// ---------------------------------------------------------------- octree

void
GradientOctree::Build(const std::vector<std::uint8_t> &    nonZero,
                      const std::array<SizeValueType, 3> & size,
                      unsigned int                         baseBlockSize,
                      const float *                        gradient)
{
  if (baseBlockSize < 1)
  {
    itkGenericExceptionMacro(<< "GradientOctree: base block size must be >= 1");
  }
  if (nonZero.size() != size[0] * size[1] * size[2])
  {
    itkGenericExceptionMacro(<< "GradientOctree: flag array does not match the volume size");
  }
  m_VolumeSize = size;
  m_BaseBlockSize = baseBlockSize;
  for (unsigned d = 0; d < 3; ++d)
  {
    m_CellGridSize[d] = (size[d] + baseBlockSize - 1) / baseBlockSize;
  }
  m_Occupied.assign(m_CellGridSize[0] * m_CellGridSize[1] * m_CellGridSize[2], 0);
  // A voxel marks every cell whose one-voxel-grown box contains it.
  const auto &        G = m_CellGridSize;
  const long          bs = baseBlockSize;
  const SizeValueType nx = size[0], ny = size[1], nz = size[2];
  m_NonZeroLower = { { static_cast<long>(nx), static_cast<long>(ny), static_cast<long>(nz) } };
  m_NonZeroUpper = { { -1, -1, -1 } };
  for (SizeValueType z = 0; z < nz; ++z)
  {
    for (SizeValueType y = 0; y < ny; ++y)
    {
      const std::uint8_t * row = nonZero.data() + (z * ny + y) * nx;
      for (SizeValueType x = 0; x < nx; ++x)
      {
        if (!row[x])
        {
          continue;
        }
        const long v[3] = { static_cast<long>(x), static_cast<long>(y), static_cast<long>(z) };
        long       lo[3], hi[3];
        for (unsigned d = 0; d < 3; ++d)
        {
          m_NonZeroLower[d] = std::min(m_NonZeroLower[d], v[d]);
          m_NonZeroUpper[d] = std::max(m_NonZeroUpper[d], v[d]);
          lo[d] = std::max<long>(0, (v[d] - 1) / bs);
          hi[d] = std::min<long>(static_cast<long>(G[d]) - 1, (v[d] + 1) / bs);
        }
        for (long cz = lo[2]; cz <= hi[2]; ++cz)
        {
          for (long cy = lo[1]; cy <= hi[1]; ++cy)
          {
            for (long cx = lo[0]; cx <= hi[0]; ++cx)
            {
              m_Occupied[(cz * G[1] + cy) * G[0] + cx] = 1;
            }
          }
        }
      }
    }
  }
  if (m_NonZeroUpper[0] < 0)
  {
    m_NonZeroLower = { { 0, 0, 0 } };
  }
  // Bricks of the occupied cells: their voxels grown by one on the
  // upper side, and the mask of the trilinear cells that can be non-zero.
  m_BrickOfCell.clear();
  m_BrickData.clear();
  m_BrickMasks.clear();
  m_BrickFloats = 0;
  m_BrickMaskWords = 0;
  if (gradient)
  {
    const long e = bs + 1; // brick edge in voxels
    m_BrickFloats = static_cast<SizeValueType>(3 * e * e * e);
    m_BrickMaskWords = static_cast<unsigned>((bs * bs * bs + 63) / 64);
    m_BrickOfCell.assign(m_Occupied.size(), -1);
    const SizeValueType occupied = static_cast<SizeValueType>(std::count(m_Occupied.begin(), m_Occupied.end(), 1));
    if (occupied > static_cast<SizeValueType>(std::numeric_limits<std::int32_t>::max()))
    {
      itkGenericExceptionMacro(<< "GradientOctree: too many occupied cells for the bricks (" << occupied << ")");
    }
    m_BrickData.assign(occupied * m_BrickFloats, 0.0f);
    m_BrickMasks.assign(occupied * m_BrickMaskWords, 0);
    std::int32_t b = 0;
    for (SizeValueType cz = 0; cz < G[2]; ++cz)
    {
      for (SizeValueType cy = 0; cy < G[1]; ++cy)
      {
        for (SizeValueType cx = 0; cx < G[0]; ++cx)
        {
          const SizeValueType cell = (cz * G[1] + cy) * G[0] + cx;
          if (!m_Occupied[cell])
          {
            continue;
          }
          m_BrickOfCell[cell] = b;
          float *         out = m_BrickData.data() + static_cast<size_t>(b) * m_BrickFloats;
          std::uint64_t * mask = m_BrickMasks.data() + static_cast<size_t>(b) * m_BrickMaskWords;
          const long x0 = static_cast<long>(cx) * bs, y0 = static_cast<long>(cy) * bs, z0 = static_cast<long>(cz) * bs;
          for (long lz = 0; lz < e; ++lz)
          {
            for (long ly = 0; ly < e; ++ly)
            {
              for (long lx = 0; lx < e; ++lx)
              {
                const long x = x0 + lx, y = y0 + ly, z = z0 + lz;
                if (x >= static_cast<long>(nx) || y >= static_cast<long>(ny) || z >= static_cast<long>(nz))
                {
                  continue;
                }
                const SizeValueType k = (static_cast<SizeValueType>(z) * ny + y) * nx + x;
                if (!nonZero[k])
                {
                  continue;
                }
                const float * gk = gradient + 3 * k;
                float *       o = out + 3 * ((lz * e + ly) * e + lx);
                o[0] = gk[0];
                o[1] = gk[1];
                o[2] = gk[2];
                // the trilinear cells of the brick (floor index in [0, bs)^3) with this corner
                for (long tz = std::max(0L, lz - 1); tz <= std::min(bs - 1, lz); ++tz)
                {
                  for (long ty = std::max(0L, ly - 1); ty <= std::min(bs - 1, ly); ++ty)
                  {
                    for (long tx = std::max(0L, lx - 1); tx <= std::min(bs - 1, lx); ++tx)
                    {
                      const long bit = (tz * bs + ty) * bs + tx;
                      mask[bit >> 6] |= std::uint64_t{ 1 } << (bit & 63);
                    }
                  }
                }
              }
            }
          }
          ++b;
        }
      }
    }
  }
  // Chessboard distance to the nearest occupied cell: the two-pass
  // chamfer transform with unit weights on all 26 neighbours is exact for it.
  {
    const long cx = static_cast<long>(G[0]), cy = static_cast<long>(G[1]), cz = static_cast<long>(G[2]);
    m_Distance.assign(m_Occupied.size(), 255);
    for (size_t c = 0; c < m_Occupied.size(); ++c)
    {
      if (m_Occupied[c])
      {
        m_Distance[c] = 0;
      }
    }
    auto pass = [&](long dir) {
      const long zb = dir > 0 ? 0 : cz - 1, yb = dir > 0 ? 0 : cy - 1, xb = dir > 0 ? 0 : cx - 1;
      for (long z = zb; z >= 0 && z < cz; z += dir)
      {
        for (long y = yb; y >= 0 && y < cy; y += dir)
        {
          for (long x = xb; x >= 0 && x < cx; x += dir)
          {
            std::uint8_t & d = m_Distance[(z * cy + y) * cx + x];
            if (d == 0)
            {
              continue;
            }
            unsigned best = d;
            // the 13 neighbours that this pass has already visited
            for (long dz = -1; dz <= 0; ++dz)
            {
              for (long dy = -1; dy <= 1; ++dy)
              {
                for (long dx = -1; dx <= 1; ++dx)
                {
                  if (dz == 0 && (dy > 0 || (dy == 0 && dx >= 0)))
                  {
                    continue;
                  }
                  const long nx2 = x + dir * dx, ny2 = y + dir * dy, nz2 = z + dir * dz;
                  if (nx2 < 0 || ny2 < 0 || nz2 < 0 || nx2 >= cx || ny2 >= cy || nz2 >= cz)
                  {
                    continue;
                  }
                  best = std::min<unsigned>(best, m_Distance[(nz2 * cy + ny2) * cx + nx2] + 1u);
                }
              }
            }
            d = static_cast<std::uint8_t>(std::min(255u, best));
          }
        }
      }
    };
    pass(1);
    pass(-1);
  }
}

bool
GradientOctree::IsOccupied(const std::array<long, 3> & index) const
{
  const long cs = m_BaseBlockSize;
  return m_Occupied[((index[2] / cs) * m_CellGridSize[1] + index[1] / cs) * m_CellGridSize[0] + index[0] / cs] != 0;
}

double
GradientOctree::GetEmptyFraction() const
{
  if (m_Occupied.empty())
  {
    return 0.0;
  }
  return 1.0 - static_cast<double>(std::count(m_Occupied.begin(), m_Occupied.end(), 1)) /
                 static_cast<double>(m_Occupied.size());
}

SizeValueType
GradientOctree::GetMemorySize() const
{
  SizeValueType n = m_Occupied.size();
  n += m_Distance.size() + m_BrickOfCell.size() * sizeof(std::int32_t) + m_BrickData.size() * sizeof(float) +
       m_BrickMasks.size() * sizeof(std::uint64_t);
  return n;
}

void
GradientVolume::Initialize()
{
  Superclass::Initialize();
  GradientImage = nullptr;
  AttenuationImage = nullptr;
  Voxels.clear();
  Voxels.shrink_to_fit();
  Octree = GradientOctree();
  Threshold = 0.0;
  MaximumMagnitude = 0.0;
  NumberOfEligibleVoxels = 0;
  DenseGradientMemorySize = 0;
}

void
GradientVolume::Graft(const DataObject * data)
{
  Superclass::Graft(data);
  if (!data)
  {
    return;
  }
  const auto * other = dynamic_cast<const GradientVolume *>(data);
  if (!other)
  {
    itkExceptionMacro(<< "cannot graft a " << data->GetNameOfClass() << " onto a GradientVolume");
  }
  GradientImage = other->GradientImage;
  AttenuationImage = other->AttenuationImage;
  Voxels = other->Voxels;
  Octree = other->Octree;
  Threshold = other->Threshold;
  MaximumMagnitude = other->MaximumMagnitude;
  NumberOfEligibleVoxels = other->NumberOfEligibleVoxels;
  DenseGradientMemorySize = other->DenseGradientMemorySize;
}

void
GradientVolume::PrintSelf(std::ostream & os, Indent indent) const
{
  Superclass::PrintSelf(os, indent);
  os << indent << "NumberOfSignificantVoxels: " << Voxels.size() << std::endl;
  os << indent << "NumberOfEligibleVoxels: " << NumberOfEligibleVoxels << std::endl;
  os << indent << "Threshold: " << Threshold << std::endl;
  os << indent << "MaximumMagnitude: " << MaximumMagnitude << std::endl;
  os << indent << "VoxelListBytes: " << GetVoxelListMemorySize() << std::endl;
  os << indent << "DenseGradientBytes: " << DenseGradientMemorySize << std::endl;
  os << indent << "OctreeBytes: " << Octree.GetMemorySize() << std::endl;
}

// ---------------------------------------------------------------- filter

GradientVolumeFilter::GradientVolumeFilter()
{
  this->SetNumberOfRequiredOutputs(2);
  this->SetNthOutput(1, this->MakeOutput(1));
  this->DynamicMultiThreadingOn();
}

ProcessObject::DataObjectPointer
GradientVolumeFilter::MakeOutput(ProcessObject::DataObjectPointerArraySizeType idx)
{
  if (idx == 1)
  {
    return GradientVolume::New().GetPointer();
  }
  return Superclass::MakeOutput(idx);
}

void
GradientVolumeFilter::GenerateInputRequestedRegion()
{
  Superclass::GenerateInputRequestedRegion();
  auto * input = const_cast<InputImageType *>(this->GetInput());
  if (input)
  {
    input->SetRequestedRegionToLargestPossibleRegion();
  }
  auto * mask = const_cast<MaskImageType *>(this->GetMaskImage());
  if (mask)
  {
    mask->SetRequestedRegionToLargestPossibleRegion();
  }
}

void
GradientVolumeFilter::VerifyInputInformation() ITKv5_CONST
{
  if (const MaskImageType * mask = this->GetMaskImage())
  {
    spinereg::CheckLabelMapMatches(this->GetInput(), mask);
  }
}

void
GradientVolumeFilter::EnlargeOutputRequestedRegion(DataObject * output)
{
  Superclass::EnlargeOutputRequestedRegion(output);
  // The image too when the request came through the GradientVolume: the
  // bundle is built from the whole gradient.
  output->SetRequestedRegionToLargestPossibleRegion();
  this->GetOutput()->SetRequestedRegionToLargestPossibleRegion();
}

void
GradientVolumeFilter::BeforeThreadedGenerateData()
{
  const InputImageType * ct = this->GetInput();
  spinereg::CheckImageIsUsable(ct, "GradientVolumeFilter: CT");
  if (ct->GetBufferedRegion() != ct->GetLargestPossibleRegion())
  {
    itkExceptionMacro(<< "the CT must be fully buffered");
  }
  if (!(m_WindowMaximum > m_WindowMinimum) || !std::isfinite(m_WindowMinimum) || !std::isfinite(m_WindowMaximum))
  {
    itkExceptionMacro(<< "bad HU window [" << m_WindowMinimum << ", " << m_WindowMaximum << "]");
  }
  if (!(m_MuWater > 0.0) || !std::isfinite(m_MuWater))
  {
    itkExceptionMacro(<< "MuWater must be positive and finite, got " << m_MuWater);
  }
  if (!(m_ThresholdValue >= 0.0) || !std::isfinite(m_ThresholdValue) ||
      (m_ThresholdMode != ThresholdModeEnum::Absolute && !(m_ThresholdValue > 0.0 && m_ThresholdValue <= 1.0)))
  {
    itkExceptionMacro(<< "bad ThresholdValue " << m_ThresholdValue
                      << " (a magnitude for Absolute, a fraction in (0, 1] otherwise)");
  }

  const auto          region = ct->GetLargestPossibleRegion();
  const auto          sz = region.GetSize();
  const SizeValueType nx = sz[0], ny = sz[1], nz = sz[2];
  const SizeValueType n = nx * ny * nz;
  const SizeValueType slice = nx * ny;

  // 1-2: windowed attenuation.
  auto mu = GradientVolume::AttenuationImageType::New();
  mu->CopyInformation(ct);
  mu->SetRegions(region);
  mu->Allocate();
  {
    const float * in = ct->GetBufferPointer();
    float *       out = mu->GetBufferPointer();
    const double  lo = m_WindowMinimum, hi = m_WindowMaximum, mw = m_MuWater;
    const double  floor = m_AttenuationRelativeToWindow ? std::max(0.0, mw * (1.0 + lo / 1000.0)) : 0.0;
    // Not per output voxel (an intermediate image): the filter's threader, by slice.
    MultiThreaderBase * mt = this->GetMultiThreader();
    mt->SetNumberOfWorkUnits(this->GetNumberOfWorkUnits());
    mt->ParallelizeArray(
      0,
      nz,
      [&](SizeValueType z) {
        for (SizeValueType k = z * slice; k < (z + 1) * slice; ++k)
        {
          const double hu = std::min(hi, std::max(lo, static_cast<double>(in[k])));
          out[k] = static_cast<float>(std::max(0.0, mw * (1.0 + hu / 1000.0)) - floor);
        }
      },
      this);
  }

  // Eligibility mask (dilated).
  std::vector<std::uint8_t> & eligible = m_Eligible;
  eligible.clear();
  if (const MaskImageType * mask = this->GetMaskImage())
  {
    eligible.assign(n, 0);
    const auto *  lab = mask->GetBufferPointer();
    SizeValueType count = 0;
    for (SizeValueType k = 0; k < n; ++k)
    {
      const bool in = m_MaskLabel == 0 ? lab[k] != 0 : static_cast<int>(lab[k]) == m_MaskLabel;
      eligible[k] = in ? 1 : 0;
      count += in ? 1 : 0;
    }
    if (count == 0)
    {
      itkExceptionMacro(<< "the mask has no voxel with label " << m_MaskLabel << " (0 means any non-zero label)");
    }
    const long r = m_MaskDilationRadius;
    if (r > 0)
    {
      // Separable box dilation along x, y, z.
      std::vector<std::uint8_t> tmp(n);
      const SizeValueType       dims[3] = { nx, ny, nz };
      const SizeValueType       strides[3] = { 1, nx, slice };
      for (unsigned axis = 0; axis < 3; ++axis)
      {
        tmp = eligible;
        const long          len = static_cast<long>(dims[axis]);
        const SizeValueType st = strides[axis];
        for (SizeValueType k = 0; k < n; ++k)
        {
          if (!tmp[k])
          {
            continue;
          }
          const long c = static_cast<long>((k / st) % dims[axis]);
          for (long o = std::max(0L, c - r); o <= std::min(len - 1, c + r); ++o)
          {
            eligible[k + (o - c) * static_cast<long>(st)] = 1;
          }
        }
      }
    }
  }

  m_Attenuation = mu;
  const auto dir = ct->GetDirection();
  const auto sp = ct->GetSpacing();
  for (unsigned r = 0; r < 3; ++r)
  {
    for (unsigned c = 0; c < 3; ++c)
    {
      m_IndexToPhysicalGradient[r][c] = dir(r, c) / (32.0 * sp[c]);
    }
  }
}

void
GradientVolumeFilter::DynamicThreadedGenerateData(const OutputImageRegionType & outputRegionForThread)
{
  // 3: Sobel gradient of the region's voxels (each reads its 27 neighbours of mu).
  const auto          sz = this->GetInput()->GetLargestPossibleRegion().GetSize();
  const SizeValueType nx = sz[0], ny = sz[1], nz = sz[2];
  const float *       m = m_Attenuation->GetBufferPointer();
  auto *              g = this->GetOutput()->GetBufferPointer();
  const auto &        R = m_IndexToPhysicalGradient;
  const auto          start = outputRegionForThread.GetIndex();
  const auto          size = outputRegionForThread.GetSize();
  for (SizeValueType z = start[2]; z < start[2] + size[2]; ++z)
  {
    const long zz[3] = { std::max<long>(0, static_cast<long>(z) - 1),
                         static_cast<long>(z),
                         std::min<long>(static_cast<long>(nz) - 1, static_cast<long>(z) + 1) };
    for (SizeValueType y = start[1]; y < start[1] + size[1]; ++y)
    {
      const long yy[3] = { std::max<long>(0, static_cast<long>(y) - 1),
                           static_cast<long>(y),
                           std::min<long>(static_cast<long>(ny) - 1, static_cast<long>(y) + 1) };
      for (SizeValueType x = start[0]; x < start[0] + size[0]; ++x)
      {
        const long              xx[3] = { std::max<long>(0, static_cast<long>(x) - 1),
                                          static_cast<long>(x),
                                          std::min<long>(static_cast<long>(nx) - 1, static_cast<long>(x) + 1) };
        static constexpr double w[3] = { 1.0, 2.0, 1.0 };
        static constexpr double dw[3] = { -1.0, 0.0, 1.0 };
        double                  gi[3] = { 0.0, 0.0, 0.0 };
        for (int c = 0; c < 3; ++c)
        {
          for (int b = 0; b < 3; ++b)
          {
            const float * row = m + (zz[c] * ny + yy[b]) * nx;
            for (int a = 0; a < 3; ++a)
            {
              const double v = row[xx[a]];
              gi[0] += dw[a] * w[b] * w[c] * v;
              gi[1] += w[a] * dw[b] * w[c] * v;
              gi[2] += w[a] * w[b] * dw[c] * v;
            }
          }
        }
        auto & o = g[(z * ny + y) * nx + x];
        for (unsigned r = 0; r < 3; ++r)
        {
          o[r] = static_cast<float>(R[r][0] * gi[0] + R[r][1] * gi[1] + R[r][2] * gi[2]);
        }
      }
    }
  }
}

void
GradientVolumeFilter::AfterThreadedGenerateData()
{
  const InputImageType *                        ct = this->GetInput();
  OutputImageType *                             out = this->GetOutput();
  auto *                                        g = out->GetBufferPointer();
  const std::vector<std::uint8_t> &             eligible = m_Eligible;
  const auto                                    sz = ct->GetLargestPossibleRegion().GetSize();
  const SizeValueType                           nx = sz[0], ny = sz[1], nz = sz[2];
  const SizeValueType                           n = nx * ny * nz;
  GradientVolume::AttenuationImageType::Pointer mu = m_Attenuation;
  m_Attenuation = nullptr;

  // 4: threshold.
  GradientVolume * gv = this->GetGradientVolume();
  double           maxMag = 0.0;
  SizeValueType    nEligible = 0;
  for (SizeValueType k = 0; k < n; ++k)
  {
    if (!eligible.empty() && !eligible[k])
    {
      continue;
    }
    ++nEligible;
    maxMag = std::max(maxMag, static_cast<double>(g[k].GetNorm()));
  }
  double threshold = 0.0;
  switch (m_ThresholdMode)
  {
    case ThresholdModeEnum::Absolute:
      threshold = m_ThresholdValue;
      break;
    case ThresholdModeEnum::FractionOfMaximum:
      threshold = m_ThresholdValue * maxMag;
      break;
    case ThresholdModeEnum::FractionOfVoxels:
    {
      if (maxMag > 0.0)
      {
        constexpr unsigned         bins = 65536;
        std::vector<SizeValueType> hist(bins, 0);
        for (SizeValueType k = 0; k < n; ++k)
        {
          if (!eligible.empty() && !eligible[k])
          {
            continue;
          }
          const auto b =
            std::min<unsigned>(bins - 1, static_cast<unsigned>(g[k].GetNorm() / maxMag * static_cast<double>(bins)));
          ++hist[b];
        }
        const double  target = m_ThresholdValue * static_cast<double>(nEligible);
        SizeValueType acc = 0;
        unsigned      b = bins;
        while (b > 0 && static_cast<double>(acc + hist[b - 1]) <= target)
        {
          acc += hist[--b];
        }
        threshold = maxMag * static_cast<double>(b) / static_cast<double>(bins);
      }
      break;
    }
  }
  // A voxel is significant when its magnitude is strictly positive and >= threshold.
  std::vector<std::uint8_t> keep(n, 0);
  SizeValueType             nKeep = 0;
  for (SizeValueType k = 0; k < n; ++k)
  {
    const double mag = g[k].GetNorm();
    const bool   k_ = (eligible.empty() || eligible[k]) && mag > 0.0 && mag >= threshold;
    keep[k] = k_ ? 1 : 0;
    nKeep += k_ ? 1 : 0;
    if (!k_)
    {
      g[k].Fill(0.0f);
    }
  }
  if (nKeep == 0)
  {
    itkExceptionMacro(<< "the gradient threshold " << threshold << " /mm^2 keeps no voxel (largest magnitude " << maxMag
                      << " over " << nEligible << " eligible voxels); lower the threshold or check the "
                      << "HU window [" << m_WindowMinimum << ", " << m_WindowMaximum << "]");
  }
  gv->Voxels.reserve(nKeep);
  for (SizeValueType z = 0; z < nz; ++z)
  {
    for (SizeValueType y = 0; y < ny; ++y)
    {
      for (SizeValueType x = 0; x < nx; ++x)
      {
        const SizeValueType k = (z * ny + y) * nx + x;
        if (!keep[k])
        {
          continue;
        }
        Index<3> idx;
        idx[0] = x;
        idx[1] = y;
        idx[2] = z;
        Point<double, 3> p;
        ct->TransformIndexToPhysicalPoint(idx, p);
        SignificantVoxel v;
        for (unsigned d = 0; d < 3; ++d)
        {
          v.Position[d] = static_cast<float>(p[d]);
          v.Gradient[d] = g[k][d];
        }
        gv->Voxels.push_back(v);
      }
    }
  }
  gv->Octree.Build(keep,
                   { { nx, ny, nz } },
                   m_OctreeBaseBlockSize,
                   m_BuildBricks ? reinterpret_cast<const float *>(out->GetBufferPointer()) : nullptr);
  gv->Threshold = threshold;
  gv->MaximumMagnitude = maxMag;
  gv->NumberOfEligibleVoxels = nEligible;
  gv->DenseGradientMemorySize = n * sizeof(GradientVolume::GradientPixelType);
  gv->GradientImage = out;
  if (m_KeepAttenuationImage)
  {
    gv->AttenuationImage = mu;
  }
  m_Eligible.clear();
  m_Eligible.shrink_to_fit();
}

void
GradientVolumeFilter::PrintSelf(std::ostream & os, Indent indent) const
{
  Superclass::PrintSelf(os, indent);
  os << indent << "WindowMinimum: " << m_WindowMinimum << std::endl;
  os << indent << "WindowMaximum: " << m_WindowMaximum << std::endl;
  os << indent << "MuWater: " << m_MuWater << std::endl;
  os << indent << "ThresholdMode: " << static_cast<int>(m_ThresholdMode) << std::endl;
  os << indent << "ThresholdValue: " << m_ThresholdValue << std::endl;
  os << indent << "MaskLabel: " << m_MaskLabel << std::endl;
  os << indent << "MaskDilationRadius: " << m_MaskDilationRadius << std::endl;
  os << indent << "KeepAttenuationImage: " << m_KeepAttenuationImage << std::endl;
  os << indent << "AttenuationRelativeToWindow: " << m_AttenuationRelativeToWindow << std::endl;
  os << indent << "OctreeBaseBlockSize: " << m_OctreeBaseBlockSize << std::endl;
  os << indent << "BuildBricks: " << m_BuildBricks << std::endl;
}

} // namespace itk
