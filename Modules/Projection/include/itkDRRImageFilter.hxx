/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkDRRImageFilter_hxx
#define itkDRRImageFilter_hxx

#include "itkDRRImageFilter.h"
#include "itkDRRAttenuationCacheFill.h"
#include "itkDRRRayTraversal.h"
#include "itkHUToAttenuationImageFilter.h"
#include "itkImageRegionIteratorWithIndex.h"
#include "itkMultiThreaderBase.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <type_traits>
#include <utility>

namespace itk
{

template <typename TInputImage, typename TOutputImage>
DRRImageFilter<TInputImage, TOutputImage>::DRRImageFilter()
{
  this->SetNumberOfRequiredInputs(1);
  this->DynamicMultiThreadingOn();
  this->ThreaderUpdateProgressOn();
}

template <typename TInputImage, typename TOutputImage>
void
DRRImageFilter<TInputImage, TOutputImage>::SetView(const XRayViewGeometry & view)
{
  m_View = view;
  this->Modified();
}

template <typename TInputImage, typename TOutputImage>
void
DRRImageFilter<TInputImage, TOutputImage>::SetTransform(const TransformType * transform)
{
  if (transform != nullptr && !transform->IsLinear())
  {
    itkExceptionMacro(<< "the transform (" << transform->GetNameOfClass()
                      << ") is not linear; a DRR needs a rigid or affine transform that maps rays to rays");
  }
  if (m_Transform.GetPointer() != transform)
  {
    m_Transform = transform;
    this->Modified();
  }
}

template <typename TInputImage, typename TOutputImage>
void
DRRImageFilter<TInputImage, TOutputImage>::SetStepLength(double step)
{
  if (!(step > 0.0) || !std::isfinite(step))
  {
    itkExceptionMacro(<< "the step length must be positive and finite (mm), got " << step);
  }
  if (Math::NotExactlyEquals(m_StepLength, step))
  {
    m_StepLength = step;
    this->Modified();
  }
}

template <typename TInputImage, typename TOutputImage>
void
DRRImageFilter<TInputImage, TOutputImage>::UseAutomaticStepLength()
{
  if (Math::NotExactlyEquals(m_StepLength, 0.0))
  {
    m_StepLength = 0.0;
    this->Modified();
  }
}

template <typename TInputImage, typename TOutputImage>
double
DRRImageFilter<TInputImage, TOutputImage>::GetEffectiveStepLength() const
{
  if (m_StepLength > 0.0)
  {
    return m_StepLength;
  }
  const InputImageType * input = this->GetInput();
  if (input == nullptr)
  {
    return 0.0;
  }
  const auto & sp = input->GetSpacing();
  return 0.5 * std::min({ sp[0], sp[1], sp[2] });
}

template <typename TInputImage, typename TOutputImage>
void
DRRImageFilter<TInputImage, TOutputImage>::SetThreshold(double thresholdHU)
{
  if (std::isnan(thresholdHU))
  {
    itkExceptionMacro(<< "the threshold must not be NaN");
  }
  if (!m_UseThreshold || Math::NotExactlyEquals(m_Threshold, thresholdHU))
  {
    m_Threshold = thresholdHU;
    m_UseThreshold = true;
    this->Modified();
  }
}

template <typename TInputImage, typename TOutputImage>
void
DRRImageFilter<TInputImage, TOutputImage>::RemoveThreshold()
{
  if (m_UseThreshold)
  {
    m_UseThreshold = false;
    this->Modified();
  }
}

template <typename TInputImage, typename TOutputImage>
void
DRRImageFilter<TInputImage, TOutputImage>::SetMuWater(double muWater)
{
  if (!(muWater > 0.0) || !std::isfinite(muWater))
  {
    itkExceptionMacro(<< "MuWater must be positive and finite (1/mm), got " << muWater);
  }
  if (Math::NotExactlyEquals(m_MuWater, muWater))
  {
    m_MuWater = muWater;
    this->Modified();
  }
}

template <typename TInputImage, typename TOutputImage>
double
DRRImageFilter<TInputImage, TOutputImage>::GetEmptyBlockFraction() const
{
  if (m_BlockNonEmpty.empty())
  {
    return 0.0;
  }
  const auto nonEmpty = std::count(m_BlockNonEmpty.begin(), m_BlockNonEmpty.end(), static_cast<unsigned char>(1));
  return 1.0 - static_cast<double>(nonEmpty) / static_cast<double>(m_BlockNonEmpty.size());
}

template <typename TInputImage, typename TOutputImage>
void
DRRImageFilter<TInputImage, TOutputImage>::VerifyPreconditions() ITKv5_CONST
{
  Superclass::VerifyPreconditions(); // throws if the input is not set
  if (!m_View.IsValid())
  {
    if (m_View.GetSize()[0] == 0 || m_View.GetSize()[1] == 0)
    {
      itkExceptionMacro(<< "no valid X-ray view: call SetView() with a valid XRayViewGeometry");
    }
    m_View.Validate(); // throws with the reason
  }
  if (m_Transform && !m_Transform->IsLinear())
  {
    itkExceptionMacro(<< "the transform (" << m_Transform->GetNameOfClass() << ") is not linear");
  }
}

template <typename TInputImage, typename TOutputImage>
void
DRRImageFilter<TInputImage, TOutputImage>::VerifyInputInformation() ITKv5_CONST
{
  // Here, not in VerifyPreconditions: ITK runs this after the input's
  // UpdateOutputInformation, so a reader upstream has read its header.
  Superclass::VerifyInputInformation();
  const InputImageType * input = this->GetInput();
  const auto             size = input->GetLargestPossibleRegion().GetSize();
  if (size[0] == 0 || size[1] == 0 || size[2] == 0)
  {
    itkExceptionMacro(<< "the input CT is empty (size " << size << ")");
  }
  const auto & sp = input->GetSpacing();
  for (unsigned a = 0; a < 3; ++a)
  {
    if (!(sp[a] > 0.0) || !std::isfinite(sp[a]))
    {
      itkExceptionMacro(<< "the input CT has an invalid spacing " << sp);
    }
  }
}

template <typename TInputImage, typename TOutputImage>
void
DRRImageFilter<TInputImage, TOutputImage>::GenerateOutputInformation()
{
  // Not the superclass: the output geometry is the view's, not the input's.
  OutputImageType *                       output = this->GetOutput();
  typename OutputImageType::RegionType    region;
  typename OutputImageType::SpacingType   spacing;
  typename OutputImageType::PointType     origin;
  typename OutputImageType::DirectionType direction;
  region.SetSize(0, m_View.GetSize()[0]);
  region.SetSize(1, m_View.GetSize()[1]);
  region.SetIndex(0, 0);
  region.SetIndex(1, 0);
  for (unsigned a = 0; a < 2; ++a)
  {
    spacing[a] = m_View.GetSpacing()[a];
    origin[a] = 0.0;
  }
  direction.SetIdentity();
  output->SetLargestPossibleRegion(region);
  output->SetSpacing(spacing);
  output->SetOrigin(origin);
  output->SetDirection(direction);
}

template <typename TInputImage, typename TOutputImage>
void
DRRImageFilter<TInputImage, TOutputImage>::GenerateInputRequestedRegion()
{
  Superclass::GenerateInputRequestedRegion();
  auto * input = const_cast<InputImageType *>(this->GetInput());
  if (input)
  {
    input->SetRequestedRegionToLargestPossibleRegion();
    if (m_StreamInput)
    {
      // The first B slices now, the cache build pulls the others slab by slab
      // (B slices each, so the reader's buffer never grows).
      auto first = input->GetLargestPossibleRegion();
      first.SetSize(2, std::min<SizeValueType>(first.GetSize(2), m_BlockSize));
      input->SetRequestedRegion(first);
    }
  }
}

template <typename TInputImage, typename TOutputImage>
void
DRRImageFilter<TInputImage, TOutputImage>::EnlargeOutputRequestedRegion(DataObject * output)
{
  Superclass::EnlargeOutputRequestedRegion(output);
  output->SetRequestedRegionToLargestPossibleRegion();
}

template <typename TInputImage, typename TOutputImage>
void
DRRImageFilter<TInputImage, TOutputImage>::UpdateAttenuationCache()
{
  InputImageType * input = const_cast<InputImageType *>(this->GetInput());
  const auto       largest = input->GetLargestPossibleRegion();
  const auto       size = largest.GetSize();
  if (!m_StreamInput && input->GetBufferedRegion() != largest)
  {
    itkExceptionMacro(<< "the input CT must be fully buffered");
  }
  // A streamed input's buffer holds one slab: its version is its pipeline's.
  const void *           buffer = m_StreamInput ? nullptr : input->GetBufferPointer();
  const ModifiedTimeType inputMTime = m_StreamInput ? input->GetPipelineMTime() : input->GetMTime();
  const ModifiedTimeType inputUpdateMTime = m_StreamInput ? 0 : input->GetUpdateMTime();
  if (m_CacheInput == static_cast<const void *>(input) && m_CacheBuffer == buffer && m_CacheInputMTime == inputMTime &&
      m_CacheInputUpdateMTime == inputUpdateMTime && Math::ExactlyEquals(m_CacheMuWater, m_MuWater) &&
      m_CacheUseThreshold == m_UseThreshold &&
      (!m_UseThreshold || Math::ExactlyEquals(m_CacheThreshold, m_Threshold)) && m_CacheBlockSize == m_BlockSize &&
      m_CacheEmptySpaceSkipping == m_EmptySpaceSkipping && m_CacheFastAxis == m_Rays.FastAxis &&
      m_PaddedSize[0] == size[0] + 2 && m_PaddedSize[1] == size[1] + 2 && m_PaddedSize[2] == size[2] + 2)
  {
    return;
  }
  m_CacheInput = nullptr; // invalid until the build below succeeds

  for (unsigned a = 0; a < 3; ++a)
  {
    m_PaddedSize[a] = size[a] + 2;
  }
  // Memory layout: the axis along which the rays mostly travel is the
  // fastest-varying one, so that consecutive Siddon steps touch the same
  // cache lines and pages (a large gain over the image's own x-fastest layout
  // for views along y or z).
  {
    const unsigned fast = m_Rays.FastAxis;
    const unsigned o1 = fast == 0 ? 1 : 0;
    const unsigned o2 = fast == 2 ? 1 : 2;
    m_Stride[fast] = 1;
    m_Stride[o1] = static_cast<OffsetValueType>(m_PaddedSize[fast]);
    m_Stride[o2] = static_cast<OffsetValueType>(m_PaddedSize[fast] * m_PaddedSize[o1]);
  }
  const SizeValueType total = m_PaddedSize[0] * m_PaddedSize[1] * m_PaddedSize[2];

  const unsigned B = m_BlockSize;
  for (unsigned a = 0; a < 3; ++a)
  {
    m_BlockGridSize[a] = (m_PaddedSize[a] + B - 1) / B;
  }
  const SizeValueType        nBlocks = m_BlockGridSize[0] * m_BlockGridSize[1] * m_BlockGridSize[2];
  std::vector<unsigned char> occupied(nBlocks, 0);

  Functor::HUToAttenuation<InputPixelType, float> toMu;
  toMu.m_MuWater = m_MuWater;
  const bool                 useThreshold = m_UseThreshold;
  const double               threshold = m_Threshold;
  const InputPixelType *     in = nullptr; // the buffered slab, from input slice inZ on
  SizeValueType              inZ = 0;
  const SizeValueType        nx = size[0], ny = size[1];
  std::atomic<SizeValueType> badVoxel{ std::numeric_limits<SizeValueType>::max() };
  std::atomic<bool>          notCompact{ false };
  const SizeValueType *      grid = m_BlockGridSize;
  const OffsetValueType *    stride = m_Stride;

  // The cache holds q = HU + 1000 (0 for mu = 0) in 16 bits while every voxel
  // so far is an integer HU that fits (mu = MuWater q / 1000 exactly, the
  // factor applied to each ray's integral): half the memory of float mu, to
  // fill and to walk. At the first voxel that does not fit (a float CT with
  // fractional values) it turns to float mu: the slices done are converted
  // exactly, the current piece is done again.
  m_CacheCompact = true;
  m_CacheRunningSums = false;
  m_CacheRunningSumsRefused = false;
  m_Mu.Resize(total, sizeof(std::uint16_t)); // not zeroed: the pass below writes every voxel, the border too

  // One work item per row of blocks (B padded slices by B padded rows), so
  // that no two threads write the same block flag; each writes all of its
  // voxels, the zero border too (one pass over the buffer, first touched by
  // the thread that fills it).
  const SizeValueType pz1 = m_PaddedSize[2], py1 = m_PaddedSize[1], px1 = m_PaddedSize[0];
  // A signed integer CT of at most 16 bits always fits; it keeps the voxels
  // of HU >= lowestKept (above -1000, and not below the threshold).
  constexpr bool shortInput =
    std::is_integral<InputPixelType>::value && std::is_signed<InputPixelType>::value && sizeof(InputPixelType) <= 2;
  const long lowestKept =
    std::max(-999L, useThreshold ? static_cast<long>(std::ceil(std::min(std::max(threshold, -1.0e6), 1.0e6))) : -999L);
  auto convertBlockRow = [&](auto * cache, SizeValueType bz, SizeValueType by) {
    using CacheValueType = std::remove_pointer_t<decltype(cache)>;
    constexpr bool        compact = std::is_same<CacheValueType, std::uint16_t>::value;
    const SizeValueType   zEnd = std::min<SizeValueType>((bz + 1) * B, pz1);
    const SizeValueType   yEnd = std::min<SizeValueType>((by + 1) * B, py1);
    const OffsetValueType sx = stride[0];
    for (SizeValueType pz = bz * B; pz < zEnd; ++pz)
    {
      if constexpr (compact && shortInput)
      {
        if (pz != 0 && pz != pz1 - 1)
        {
          // Every value fits: q = HU + 1000 from the lowest kept HU on.
          DRRImageFilterDetail::FillCompactRows(in + (pz - 1 - inZ) * ny * nx,
                                                nx,
                                                cache + pz * stride[2],
                                                stride,
                                                by * B,
                                                yEnd,
                                                py1,
                                                B,
                                                grid[0],
                                                occupied.data() + (bz * grid[1] + by) * grid[0],
                                                lowestKept);
          continue;
        }
      }
      for (SizeValueType py = by * B; py < yEnd; ++py)
      {
        if (compact && notCompact.load(std::memory_order_relaxed))
        {
          return; // the piece is done again as float
        }
        CacheValueType * dst = cache + pz * stride[2] + py * stride[1];
        if (pz == 0 || pz == pz1 - 1 || py == 0 || py == py1 - 1)
        {
          for (SizeValueType px = 0; px < px1; ++px)
          {
            dst[static_cast<OffsetValueType>(px) * sx] = CacheValueType{};
          }
          continue;
        }
        dst[0] = CacheValueType{};
        dst[static_cast<OffsetValueType>(px1 - 1) * sx] = CacheValueType{};
        dst += sx;
        const InputPixelType * src = in + ((pz - 1 - inZ) * ny + (py - 1)) * nx;
        unsigned char *        occRow = occupied.data() + (bz * grid[1] + py / B) * grid[0];
        SizeValueType          kx = 0, nextBlock = B - 1; // the block of padded column x + 1, without a division
        for (SizeValueType x = 0; x < nx; ++x)
        {
          if (x == nextBlock)
          {
            ++kx;
            nextBlock += B;
          }
          const InputPixelType hu = src[x];
          const double         h = static_cast<double>(hu);
          CacheValueType       m{};
          if (!std::isfinite(h))
          {
            // The lowest such index, whichever thread finds it first.
            const SizeValueType bad = ((pz - 1) * ny + (py - 1)) * nx + x;
            SizeValueType       seen = badVoxel.load(std::memory_order_relaxed);
            while (bad < seen && !badVoxel.compare_exchange_weak(seen, bad))
            {}
          }
          else if (!useThreshold || !(h < threshold))
          {
            if constexpr (compact)
            {
              const double q = h + 1000.0; // exact for any integer HU
              if (q > 0.0)
              {
                // q in (0, 65535] truncated, and an integer if that is q.
                const CacheValueType iq = q <= 65535.0 ? static_cast<CacheValueType>(q) : CacheValueType{};
                if (iq != 0 && (std::is_integral<InputPixelType>::value || static_cast<double>(iq) == q))
                {
                  m = iq;
                }
                else
                {
                  notCompact.store(true, std::memory_order_relaxed);
                }
              }
            }
            else
            {
              m = toMu(hu);
            }
          }
          dst[static_cast<OffsetValueType>(x) * sx] = m;
          if (m > CacheValueType{})
          {
            occRow[kx] = 1;
          }
        }
      }
    }
  };
  // The compact slices [0, slices) as float mu, the same values the float
  // pass gives (q = 0 is mu = 0, else mu = toMu(q - 1000)).
  auto toFloatCache = [&](SizeValueType slices) {
    DRRImageFilterDetail::AttenuationBuffer floatMu;
    floatMu.Resize(total, sizeof(float));
    const std::uint16_t * q = m_Mu.template Data<std::uint16_t>();
    float *               f = floatMu.template Data<float>();
    this->GetMultiThreader()->ParallelizeArray(
      0,
      std::min(slices, pz1),
      [&](SizeValueType pz) {
        for (SizeValueType py = 0; py < py1; ++py)
        {
          for (SizeValueType px = 0; px < px1; ++px)
          {
            const OffsetValueType k = static_cast<OffsetValueType>(pz) * stride[2] +
                                      static_cast<OffsetValueType>(py) * stride[1] +
                                      static_cast<OffsetValueType>(px) * stride[0];
            f[k] = q[k] == 0 ? 0.0f : toMu(static_cast<InputPixelType>(static_cast<int>(q[k]) - 1000));
          }
        }
      },
      nullptr);
    m_Mu = std::move(floatMu);
    m_CacheCompact = false;
  };

  // A streamed input is pulled one slab of B slices at a time: the reader's
  // buffer is then small, and its fresh pages, each a page fault, are few.
  const SizeValueType slabsPerPiece = m_StreamInput ? 1 : grid[2];
  // The block rows of slabs [bz0, bz1), converted in parallel.
  auto convertSlabs = [&](auto * cache, SizeValueType bz0, SizeValueType bz1) {
    this->GetMultiThreader()->ParallelizeArray(
      bz0 * grid[1],
      bz1 * grid[1],
      [&](SizeValueType k) { convertBlockRow(cache, k / grid[1], k % grid[1]); },
      nullptr);
  };
  this->GetMultiThreader()->SetNumberOfWorkUnits(this->GetNumberOfWorkUnits());
  for (SizeValueType bz0 = 0; bz0 < grid[2]; bz0 += slabsPerPiece)
  {
    const SizeValueType bz1 = std::min(grid[2], bz0 + slabsPerPiece);
    // Input slices [z0, z1) of padded slices [bz0 B, bz1 B).
    const SizeValueType z0 = std::max<SizeValueType>(bz0 * B, 1) - 1;
    const SizeValueType z1 = std::min<SizeValueType>(bz1 * B, size[2] + 1) - 1;
    if (z1 > z0)
    {
      auto piece = largest;
      piece.SetIndex(2, largest.GetIndex(2) + static_cast<IndexValueType>(z0));
      piece.SetSize(2, z1 - z0);
      if (m_StreamInput && !input->GetBufferedRegion().IsInside(piece))
      {
        auto read = piece; // B slices where the CT has them, as the first request
        read.SetSize(2, std::min<SizeValueType>(size[2] - z0, B));
        input->SetRequestedRegion(read);
        input->PropagateRequestedRegion();
        input->UpdateOutputData();
      }
      const auto buffered = input->GetBufferedRegion();
      if (!buffered.IsInside(piece) || buffered.GetSize(0) != size[0] || buffered.GetSize(1) != size[1])
      {
        itkExceptionMacro(<< "the input CT did not provide the slices " << z0 << " to " << z1 - 1);
      }
      in = input->GetBufferPointer();
      inZ = static_cast<SizeValueType>(buffered.GetIndex(2) - largest.GetIndex(2));
    }
    if (m_CacheCompact)
    {
      std::uint16_t * cache = m_Mu.template Data<std::uint16_t>();
      convertSlabs(cache, bz0, bz1);
      if (notCompact.load())
      {
        toFloatCache(bz0 * B);
      }
    }
    if (!m_CacheCompact)
    {
      float * cache = m_Mu.template Data<float>();
      convertSlabs(cache, bz0, bz1);
    }
  }
  if (badVoxel.load() != std::numeric_limits<SizeValueType>::max())
  {
    const SizeValueType v = badVoxel.load();
    m_Mu.Clear();
    m_BlockNonEmpty.clear();
    itkExceptionMacro(<< "the input CT holds a non-finite value (NaN or infinity), e.g. at index [" << v % nx << ", "
                      << (v / nx) % ny << ", " << v / (nx * ny) << "] of the buffered region");
  }

  // A trilinear sample in block k uses voxels up to one voxel outside the
  // block, so a block counts as non-empty when it or any of its 26
  // neighbours holds a non-zero voxel (conservative for Siddon too).
  if (m_EmptySpaceSkipping)
  {
    DRRImageFilterDetail::DilateBlockFlags(occupied, grid, m_BlockNonEmpty);
  }
  else
  {
    m_BlockNonEmpty.assign(nBlocks, 1);
  }

  m_CacheInput = input;
  m_CacheBuffer = buffer;
  m_CacheInputMTime = inputMTime;
  m_CacheInputUpdateMTime = inputUpdateMTime;
  m_CacheMuWater = m_MuWater;
  m_CacheUseThreshold = m_UseThreshold;
  m_CacheThreshold = m_Threshold;
  m_CacheBlockSize = m_BlockSize;
  m_CacheEmptySpaceSkipping = m_EmptySpaceSkipping;
  m_CacheFastAxis = m_Rays.FastAxis;
}

template <typename TInputImage, typename TOutputImage>
void
DRRImageFilter<TInputImage, TOutputImage>::UpdateCacheEncoding()
{
  // Siddon's walks read a compact cache faster as running sums (a run of
  // voxels is then one difference), where every q allows them; trilinear
  // reads the values. Either is made from the other in place.
  if (!m_CacheCompact)
  {
    return;
  }
  const SizeValueType     total = m_PaddedSize[0] * m_PaddedSize[1] * m_PaddedSize[2];
  constexpr SizeValueType chunk = SizeValueType{ 1 } << 17; // values a work item
  std::uint16_t *         q = m_Mu.template Data<std::uint16_t>();
  auto                    parallel = [this](SizeValueType n, auto && fn) {
    this->GetMultiThreader()->ParallelizeArray(0, n, fn, nullptr);
  };
  const bool siddon = m_Method == MethodEnum::Siddon;
  if (siddon && !m_CacheRunningSums && !m_CacheRunningSumsRefused)
  {
    m_CacheRunningSums = DRRImageFilterDetail::MakeRunningQ16(q, total, chunk, parallel);
    m_CacheRunningSumsRefused = !m_CacheRunningSums;
  }
  else if (!siddon && m_CacheRunningSums)
  {
    DRRImageFilterDetail::UndoRunningQ16(q, total, chunk, parallel);
    m_CacheRunningSums = false;
  }
}

template <typename TInputImage, typename TOutputImage>
auto
DRRImageFilter<TInputImage, TOutputImage>::ComputeRayGeometry(const XRayViewGeometry & view) const -> RayGeometry
{
  RayGeometry            rays{};
  const InputImageType * input = this->GetInput();
  using P3 = Point<double, 3>;

  // World -> CT physical: p_ct = A x + b (linear transforms only).
  double A[3][3] = { { 1, 0, 0 }, { 0, 1, 0 }, { 0, 0, 1 } };
  double b[3] = { 0, 0, 0 };
  if (m_Transform)
  {
    P3 zero;
    zero.Fill(0.0);
    const P3 t0 = m_Transform->TransformPoint(zero);
    for (unsigned r = 0; r < 3; ++r)
    {
      b[r] = t0[r];
    }
    for (unsigned c = 0; c < 3; ++c)
    {
      P3 e;
      e.Fill(0.0);
      e[c] = 1.0;
      const P3 tc = m_Transform->TransformPoint(e);
      for (unsigned r = 0; r < 3; ++r)
      {
        A[r][c] = tc[r] - t0[r];
      }
    }
  }
  // CT physical -> padded continuous index: q = Minv (p - origin) - start + 1.
  const auto   invDir = input->GetInverseDirection();
  const auto & ctSpacing = input->GetSpacing();
  double       Minv[3][3]; // (D S)^-1 = S^-1 D^-1
  for (unsigned r = 0; r < 3; ++r)
  {
    for (unsigned c = 0; c < 3; ++c)
    {
      Minv[r][c] = invDir(r, c) / ctSpacing[r];
    }
  }
  const auto & origin = input->GetOrigin();
  const auto   start = input->GetLargestPossibleRegion().GetIndex();
  double       G[3][3];
  double       g[3];
  for (unsigned r = 0; r < 3; ++r)
  {
    g[r] = 1.0 - static_cast<double>(start[r]);
    for (unsigned c = 0; c < 3; ++c)
    {
      double s = 0.0;
      for (unsigned k = 0; k < 3; ++k)
      {
        s += Minv[r][k] * A[k][c];
      }
      G[r][c] = s;
      g[r] += Minv[r][c] * (b[c] - origin[c]);
    }
  }
  const auto & src = view.GetSource();
  const auto & det = view.GetDetectorOrigin();
  const auto & u = view.GetDetectorU();
  const auto & v = view.GetDetectorV();
  const auto & sp = view.GetSpacing();
  for (unsigned r = 0; r < 3; ++r)
  {
    double s0 = g[r], d0 = 0.0, du = 0.0, dv = 0.0;
    for (unsigned c = 0; c < 3; ++c)
    {
      s0 += G[r][c] * src[c];
      d0 += G[r][c] * (det[c] - src[c]);
      du += G[r][c] * sp[0] * u[c];
      dv += G[r][c] * sp[1] * v[c];
    }
    rays.Source[r] = s0;
    rays.Dir0[r] = d0;
    rays.DirU[r] = du;
    rays.DirV[r] = dv;
  }
  // Dominant axis (in voxel steps) of the central ray.
  const double ci = 0.5 * (static_cast<double>(view.GetSize()[0]) - 1.0);
  const double cj = 0.5 * (static_cast<double>(view.GetSize()[1]) - 1.0);
  double       best = -1.0;
  for (unsigned a = 0; a < 3; ++a)
  {
    const double da = std::abs(rays.Dir0[a] + ci * rays.DirU[a] + cj * rays.DirV[a]);
    if (da > best)
    {
      best = da;
      rays.FastAxis = a;
    }
  }
  return rays;
}

template <typename TInputImage, typename TOutputImage>
unsigned int
DRRImageFilter<TInputImage, TOutputImage>::GetPreferredMemoryAxis(const XRayViewGeometry & view) const
{
  if (this->GetInput() == nullptr)
  {
    itkExceptionMacro(<< "GetPreferredMemoryAxis needs an input");
  }
  return this->ComputeRayGeometry(view).FastAxis;
}

template <typename TInputImage, typename TOutputImage>
void
DRRImageFilter<TInputImage, TOutputImage>::BeforeThreadedGenerateData()
{
  m_Rays = this->ComputeRayGeometry(m_View); // also picks the cache's memory layout
  m_EffectiveStep = this->GetEffectiveStepLength();
  this->UpdateAttenuationCache();
  this->UpdateCacheEncoding();
  DRRImageFilterDetail::BlockColumnRanges(m_BlockNonEmpty.data(), m_BlockGridSize, m_Rays.FastAxis, m_BlockColumns);
  m_IntersectingRaysAccumulator = 0;
  m_NumberOfIntersectingRays = 0;
}

template <typename TInputImage, typename TOutputImage>
template <typename TCacheValue>
DRRImageFilterDetail::SiddonVolume<TCacheValue>
DRRImageFilter<TInputImage, TOutputImage>::SiddonCache() const
{
  return { m_Mu.template Data<TCacheValue>(),
           m_PaddedSize,
           m_Stride,
           m_BlockNonEmpty.data(),
           m_BlockGridSize,
           m_BlockSize,
           m_Rays.FastAxis,
           m_BlockColumns.data() };
}

template <typename TInputImage, typename TOutputImage>
template <bool VTrilinear, typename TCacheValue>
double
DRRImageFilter<TInputImage, TOutputImage>::IntegrateRay(const double o[3],
                                                        const double d[3],
                                                        double       lambdaIn,
                                                        double       lambdaOut,
                                                        double       dLambda) const
{
  const TCacheValue *   mu = m_Mu.template Data<TCacheValue>();
  const unsigned char * nonEmpty = m_BlockNonEmpty.data();
  const double          invB = 1.0 / static_cast<double>(m_BlockSize);
  // Block cells: block k covers padded voxel cells [kB - 0.5, (k+1)B - 0.5).
  double w0[3], dw[3], v0[3];
  for (unsigned a = 0; a < 3; ++a)
  {
    w0[a] = (o[a] + 0.5) * invB;
    dw[a] = d[a] * invB;
    v0[a] = o[a] + 0.5; // voxel cells: voxel k covers [k - 0.5, k + 0.5)
  }
  const OffsetValueType   blockStride[3] = { 1,
                                             static_cast<OffsetValueType>(m_BlockGridSize[0]),
                                             static_cast<OffsetValueType>(m_BlockGridSize[0] * m_BlockGridSize[1]) };
  const SizeValueType *   padded = m_PaddedSize;
  const OffsetValueType * stride = m_Stride;

  double sum = 0.0;
  if (!VTrilinear)
  {
    return DRRImageFilterDetail::SiddonRay(v0, d, lambdaIn, lambdaOut, this->template SiddonCache<TCacheValue>());
  }

  // Trilinear: midpoint rule with n samples over [lambdaIn, lambdaOut].
  const double          range = lambdaOut - lambdaIn;
  const SizeValueType   n = std::max<SizeValueType>(1, static_cast<SizeValueType>(std::ceil(range / dLambda - 1e-9)));
  const double          h = range / static_cast<double>(n);
  const OffsetValueType maxIndex[3] = { static_cast<OffsetValueType>(padded[0]) - 2,
                                        static_cast<OffsetValueType>(padded[1]) - 2,
                                        static_cast<OffsetValueType>(padded[2]) - 2 };
  DRRImageFilterDetail::WalkGrid(
    w0,
    dw,
    lambdaIn,
    lambdaOut,
    m_BlockGridSize,
    blockStride,
    [&](const OffsetValueType *, OffsetValueType block, double la, double lb) {
      if (!nonEmpty[block])
      {
        return;
      }
      OffsetValueType k0 = DRRImageFilterDetail::CeilToOffset((la - lambdaIn) / h - 0.5);
      OffsetValueType k1 = DRRImageFilterDetail::CeilToOffset((lb - lambdaIn) / h - 0.5);
      k0 = std::max<OffsetValueType>(k0, 0);
      k1 = std::min<OffsetValueType>(k1, static_cast<OffsetValueType>(n));
      for (OffsetValueType k = k0; k < k1; ++k)
      {
        const double    lambda = lambdaIn + (static_cast<double>(k) + 0.5) * h;
        OffsetValueType i[3];
        double          f[3];
        for (unsigned a = 0; a < 3; ++a)
        {
          const double    q = o[a] + lambda * d[a];
          double          fl = std::floor(q);
          OffsetValueType c = static_cast<OffsetValueType>(fl);
          double          fr = q - fl;
          if (c < 0)
          {
            c = 0;
            fr = 0.0;
          }
          else if (c > maxIndex[a])
          {
            c = maxIndex[a];
            fr = 1.0;
          }
          i[a] = c;
          f[a] = fr;
        }
        const TCacheValue *   p = mu + i[0] * stride[0] + i[1] * stride[1] + i[2] * stride[2];
        const OffsetValueType s0 = stride[0], s1 = stride[1], s2 = stride[2];
        auto                  at = [p](OffsetValueType k) { return DRRImageFilterDetail::CacheValueAt(p, k); };
        const double          c00 = at(0) + f[0] * (at(s0) - at(0));
        const double          c10 = at(s1) + f[0] * (at(s1 + s0) - at(s1));
        const double          c01 = at(s2) + f[0] * (at(s2 + s0) - at(s2));
        const double          c11 = at(s2 + s1) + f[0] * (at(s2 + s1 + s0) - at(s2 + s1));
        const double          c0 = c00 + f[1] * (c10 - c00);
        const double          c1 = c01 + f[1] * (c11 - c01);
        sum += c0 + f[2] * (c1 - c0);
      }
    });
  return sum * h;
}

template <typename TInputImage, typename TOutputImage>
void
DRRImageFilter<TInputImage, TOutputImage>::DynamicThreadedGenerateData(const OutputImageRegionType & region)
{
  OutputImageType * output = this->GetOutput();
  const bool        trilinear = (m_Method == MethodEnum::Trilinear);
  // Clip box in padded continuous index: the voxel boxes [0.5, N + 0.5] for
  // Siddon; for trilinear the interpolant (zero outside) is non-zero on (0, N + 1).
  double lo[3], hi[3];
  for (unsigned a = 0; a < 3; ++a)
  {
    const double n = static_cast<double>(m_PaddedSize[a] - 2);
    lo[a] = trilinear ? 0.0 : 0.5;
    hi[a] = trilinear ? n + 1.0 : n + 0.5;
  }
  const auto &  src = m_View.GetSource();
  const auto &  det = m_View.GetDetectorOrigin();
  const auto &  u = m_View.GetDetectorU();
  const auto &  v = m_View.GetDetectorV();
  const auto &  sp = m_View.GetSpacing();
  SizeValueType hits = 0;

  const IndexValueType i0 = region.GetIndex(0);
  const IndexValueType j0 = region.GetIndex(1);
  const IndexValueType i1 = i0 + static_cast<IndexValueType>(region.GetSize(0));
  const IndexValueType j1 = j0 + static_cast<IndexValueType>(region.GetSize(1));
  // The detector in bands of up to 128 rows, column by column within a
  // band: a ray reads a new row of the cache at each crossing, and the rays
  // of the next column read mostly the same rows while they are still in
  // the processor's second-level cache (row by row, a detector row's rays
  // read more than it holds before the next row needs them).
  constexpr IndexValueType band = 128;
  OutputPixelType * const  buffer = output->GetBufferPointer();
  const OffsetValueType    rowStride = static_cast<OffsetValueType>(output->GetBufferedRegion().GetSize(0));

  // The ray of pixel (i, j): its direction d, its clipped range [lin, lout]
  // of lambda and its world length; false if it misses the volume.
  struct Ray
  {
    double d[3];
    double lin, lout, worldLength;
  };
  auto setUp = [&](IndexValueType i, IndexValueType j, Ray & ray) {
    const double di = static_cast<double>(i), dj = static_cast<double>(j);
    double       worldLength2 = 0.0;
    for (unsigned a = 0; a < 3; ++a)
    {
      ray.d[a] = m_Rays.Dir0[a] + di * m_Rays.DirU[a] + dj * m_Rays.DirV[a];
      const double w = det[a] + di * sp[0] * u[a] + dj * sp[1] * v[a] - src[a];
      worldLength2 += w * w;
    }
    ray.worldLength = std::sqrt(worldLength2);
    // Slab clipping of lambda in [0, 1].
    ray.lin = 0.0;
    ray.lout = 1.0;
    for (unsigned a = 0; a < 3; ++a)
    {
      if (std::abs(ray.d[a]) < 1e-300)
      {
        if (m_Rays.Source[a] < lo[a] || m_Rays.Source[a] > hi[a])
        {
          return false;
        }
        continue;
      }
      const double r = 1.0 / ray.d[a];
      double       t0 = (lo[a] - m_Rays.Source[a]) * r;
      double       t1 = (hi[a] - m_Rays.Source[a]) * r;
      if (t0 > t1)
      {
        std::swap(t0, t1);
      }
      ray.lin = std::max(ray.lin, t0);
      ray.lout = std::min(ray.lout, t1);
      if (!(ray.lout > ray.lin))
      {
        return false;
      }
    }
    return true;
  };
  // A compact cache holds q = HU + 1000: mu = MuWater q / 1000.
  const double scale = m_CacheCompact ? m_CacheMuWater * 0.001 : 1.0;
  auto         integrate = [&](const Ray & ray) {
    auto one = [&](auto cacheValue) {
      using CacheValueType = decltype(cacheValue);
      if constexpr (std::is_same<CacheValueType, DRRImageFilterDetail::RunningQ16>::value)
      {
        return this->template IntegrateRay<false, CacheValueType>(m_Rays.Source, ray.d, ray.lin, ray.lout, 0.0);
      }
      else
      {
        return trilinear
                         ? this->template IntegrateRay<true, CacheValueType>(
                     m_Rays.Source, ray.d, ray.lin, ray.lout, m_EffectiveStep / ray.worldLength)
                         : this->template IntegrateRay<false, CacheValueType>(m_Rays.Source, ray.d, ray.lin, ray.lout, 0.0);
      }
    };
    const double integral = m_CacheRunningSums ? one(DRRImageFilterDetail::RunningQ16{}) * scale
                                    : m_CacheCompact   ? one(std::uint16_t{}) * scale
                                                       : one(float{});
    return static_cast<OutputPixelType>(integral * ray.worldLength);
  };
  // Two rays that both take the slab walk go crossing by crossing in turn.
  const unsigned f = m_Rays.FastAxis;
  const bool     pairs = !trilinear && m_Stride[f] == 1;
  auto           integratePair = [&](const Ray & a, const Ray & b, OutputPixelType * pa, OutputPixelType * pb) {
    auto two = [&](auto cacheValue) {
      using CacheValueType = decltype(cacheValue);
      const auto   vol = this->template SiddonCache<CacheValueType>();
      const double v0[3] = { m_Rays.Source[0] + 0.5, m_Rays.Source[1] + 0.5, m_Rays.Source[2] + 0.5 };
      double       ra, rb;
      DRRImageFilterDetail::SiddonSlabWalkPair(v0, a.d, a.lin, a.lout, v0, b.d, b.lin, b.lout, vol, &ra, &rb);
      *pa = static_cast<OutputPixelType>(ra * scale * a.worldLength);
      *pb = static_cast<OutputPixelType>(rb * scale * b.worldLength);
    };
    if (m_CacheRunningSums)
    {
      two(DRRImageFilterDetail::RunningQ16{});
    }
    else if (m_CacheCompact)
    {
      two(std::uint16_t{});
    }
    else
    {
      two(float{});
    }
  };

  for (IndexValueType jb = j0; jb < j1; jb += band)
  {
    typename OutputImageType::IndexType index;
    index[0] = i0;
    index[1] = jb;
    OutputPixelType * const bandStart = buffer + output->ComputeOffset(index);
    const IndexValueType    je = std::min(j1, jb + band);
    for (IndexValueType i = i0; i < i1; ++i)
    {
      // Pixels (i, j) of the band, in pairs.
      Ray               held;
      OutputPixelType * heldPixel = nullptr;
      for (IndexValueType j = jb; j < je; ++j)
      {
        OutputPixelType * pixel = bandStart + (i - i0) + (j - jb) * rowStride;
        Ray               ray;
        if (!setUp(i, j, ray))
        {
          *pixel = OutputPixelType{};
          continue;
        }
        ++hits;
        if (!pairs || !DRRImageFilterDetail::SlabWalkPays(ray.d, f))
        {
          *pixel = integrate(ray);
          continue;
        }
        if (!heldPixel)
        {
          held = ray;
          heldPixel = pixel;
          continue;
        }
        integratePair(held, ray, heldPixel, pixel);
        heldPixel = nullptr;
      }
      if (heldPixel)
      {
        *heldPixel = integrate(held);
      }
    }
  }
  m_IntersectingRaysAccumulator += hits;
}

template <typename TInputImage, typename TOutputImage>
void
DRRImageFilter<TInputImage, TOutputImage>::AfterThreadedGenerateData()
{
  m_NumberOfIntersectingRays = m_IntersectingRaysAccumulator.load();
  if (m_NumberOfIntersectingRays == 0)
  {
    if (m_ErrorOnNoIntersection)
    {
      itkExceptionMacro(<< "no ray of the view meets the CT volume: check the view geometry and the transform");
    }
    itkWarningMacro(<< "no ray of the view meets the CT volume; the DRR is all zero");
  }
}

template <typename TInputImage, typename TOutputImage>
void
DRRImageFilter<TInputImage, TOutputImage>::PrintSelf(std::ostream & os, Indent indent) const
{
  Superclass::PrintSelf(os, indent);
  os << indent << "View: " << (m_View.IsValid() ? "valid" : "unset or invalid") << std::endl;
  if (m_View.IsValid())
  {
    m_View.Print(os, indent.GetNextIndent());
  }
  os << indent << "Transform: ";
  if (m_Transform)
  {
    os << m_Transform->GetNameOfClass() << std::endl;
  }
  else
  {
    os << "(identity)" << std::endl;
  }
  os << indent << "Method: " << m_Method << std::endl;
  os << indent << "StepLength: " << m_StepLength << (m_StepLength > 0.0 ? "" : " (automatic)") << std::endl;
  os << indent << "UseThreshold: " << m_UseThreshold << std::endl;
  os << indent << "Threshold: " << m_Threshold << std::endl;
  os << indent << "MuWater: " << m_MuWater << std::endl;
  os << indent << "BlockSize: " << m_BlockSize << std::endl;
  os << indent << "EmptySpaceSkipping: " << m_EmptySpaceSkipping << std::endl;
  os << indent << "StreamInput: " << m_StreamInput << std::endl;
  os << indent << "ErrorOnNoIntersection: " << m_ErrorOnNoIntersection << std::endl;
  os << indent << "NumberOfIntersectingRays: " << m_NumberOfIntersectingRays << std::endl;
}
} // namespace itk

#endif
