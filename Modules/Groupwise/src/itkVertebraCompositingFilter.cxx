/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkVertebraCompositingFilter.h"

#include "itkSpineRegIO.h"
#include "itkSpineRegLabelUtilities.h"
#include "itkSpineRegNumerics.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace itk
{
namespace
{
/** Sub-volume value outside a vertebra in background mode: loses every maximum. */
constexpr float kTransparent = -4000.0f;
/** The inverse of a 3x3 matrix, singular only where the determinant is 0 or
 * not finite. Not spinereg::Mat3Inverse: that one has a relative singularity
 * test and divides by the determinant, which would change these results in
 * the last bit. */
bool
Inverse3(const double * a, double * inv)
{
  const double det =
    a[0] * (a[4] * a[8] - a[5] * a[7]) - a[1] * (a[3] * a[8] - a[5] * a[6]) + a[2] * (a[3] * a[7] - a[4] * a[6]);
  if (!(std::abs(det) > 1e-300) || !std::isfinite(det))
  {
    return false;
  }
  const double id = 1.0 / det;
  inv[0] = (a[4] * a[8] - a[5] * a[7]) * id;
  inv[1] = (a[2] * a[7] - a[1] * a[8]) * id;
  inv[2] = (a[1] * a[5] - a[2] * a[4]) * id;
  inv[3] = (a[5] * a[6] - a[3] * a[8]) * id;
  inv[4] = (a[0] * a[8] - a[2] * a[6]) * id;
  inv[5] = (a[2] * a[3] - a[0] * a[5]) * id;
  inv[6] = (a[3] * a[7] - a[4] * a[6]) * id;
  inv[7] = (a[1] * a[6] - a[0] * a[7]) * id;
  inv[8] = (a[0] * a[4] - a[1] * a[3]) * id;
  return true;
}

/** Integer candidates [i0, i1) within [a, b) of the line s + m i meeting the
 * box [-0.5, hi_d) on every axis (a superset; callers test each voxel). */
bool
LineBoxInterval(const double * s, const double * m, const double * hi, long a, long b, long & i0, long & i1)
{
  double tlo = static_cast<double>(a), thi = static_cast<double>(b - 1);
  for (int d = 0; d < 3; ++d)
  {
    if (std::abs(m[d]) < 1e-12)
    {
      if (s[d] < -0.5 || s[d] >= hi[d])
      {
        return false;
      }
      continue;
    }
    double t1 = (-0.5 - s[d]) / m[d], t2 = (hi[d] - s[d]) / m[d];
    if (t1 > t2)
    {
      std::swap(t1, t2);
    }
    tlo = std::max(tlo, t1);
    thi = std::min(thi, t2);
  }
  if (tlo > thi)
  {
    return false;
  }
  i0 = std::max(a, static_cast<long>(std::floor(tlo)) - 1);
  i1 = std::min(b, static_cast<long>(std::ceil(thi)) + 2);
  return i0 < i1;
}

inline bool
Inside(double x, double y, double z, const double * hi)
{
  return x >= -0.5 && x < hi[0] && y >= -0.5 && y < hi[1] && z >= -0.5 && z < hi[2];
}

/** The voxels of the box [lo, lo + m) of a label map of size n that a tissue
 * shell covers (1, box order): the seed voxels (those whose label `seed`
 * accepts), then every unlabelled voxel within shellMM of them by
 * 6-neighbour steps (a step the spacing along its axis), grown front by
 * front. */
template <typename TSeed>
std::vector<unsigned char>
GrowTissueShell(const spinereg::LabelPixelType * lab,
                const long *                     n,
                const long *                     lo,
                const long *                     m,
                const Vector<double, 3> &        spacing,
                double                           shellMM,
                TSeed &&                         seed)
{
  const size_t               nb = static_cast<size_t>(m[0]) * m[1] * m[2];
  const long                 bs[3] = { 1, m[0], m[0] * m[1] };
  std::vector<unsigned char> shell(nb, 0);
  std::vector<float>         dist(nb, std::numeric_limits<float>::infinity());
  std::vector<size_t>        front, next;
  auto                       labelAt = [&](size_t b) {
    const long c[3] = { static_cast<long>(b % m[0]) + lo[0],
                        static_cast<long>((b / m[0]) % m[1]) + lo[1],
                        static_cast<long>(b / (m[0] * m[1])) + lo[2] };
    return lab[static_cast<size_t>(c[0]) + n[0] * (c[1] + n[1] * static_cast<size_t>(c[2]))];
  };
  for (size_t b = 0; b < nb; ++b)
  {
    if (seed(labelAt(b)))
    {
      shell[b] = 1;
      dist[b] = 0.0f;
      front.push_back(b);
    }
  }
  while (!front.empty())
  {
    next.clear();
    for (const size_t b : front)
    {
      const long c[3] = { static_cast<long>(b % m[0]),
                          static_cast<long>((b / m[0]) % m[1]),
                          static_cast<long>(b / (m[0] * m[1])) };
      for (int d = 0; d < 3; ++d)
      {
        const double dd = dist[b] + spacing[d];
        if (dd > shellMM + 1e-9)
        {
          continue;
        }
        for (const int sgn : { -1, 1 })
        {
          if ((sgn < 0 && c[d] == 0) || (sgn > 0 && c[d] + 1 >= m[d]))
          {
            continue;
          }
          const size_t w = b + sgn * bs[d];
          if (dd < dist[w] && labelAt(w) == 0)
          {
            if (!shell[w])
            {
              next.push_back(w);
            }
            shell[w] = 1;
            dist[w] = static_cast<float>(dd);
          }
        }
      }
    }
    front.swap(next);
  }
  return shell;
}

/** The voxels the background keeps (1) and those inpainting replaces (0):
 * every labelled voxel and, with a tissue shell, every unlabelled one within
 * shellMM of a label (GrowTissueShell, as the blocks' shells), among them the
 * bone's partial-volume rim that a tight label map leaves outside it. The
 * shell is grown only over the labels' bounding box (CT indices [lo, hi],
 * from the labels' LabelInfo) grown by it. */
std::vector<unsigned char>
BackgroundKnownVoxels(const spinereg::LabelPixelType * lab,
                      const long *                     n,
                      const Vector<double, 3> &        spacing,
                      double                           shellMM,
                      const long *                     labelsLo,
                      const long *                     labelsHi)
{
  const size_t               nv = static_cast<size_t>(n[0]) * n[1] * n[2];
  std::vector<unsigned char> known(nv);
  for (size_t v = 0; v < nv; ++v)
  {
    known[v] = lab[v] == 0;
  }
  if (!(shellMM > 0.0) || labelsHi[0] < labelsLo[0])
  {
    return known;
  }
  long lo[3], m[3];
  for (int d = 0; d < 3; ++d)
  {
    const long r = static_cast<long>(std::ceil(shellMM / spacing[d])) + 1;
    lo[d] = std::max(0L, labelsLo[d] - r);
    m[d] = std::min(n[d] - 1, labelsHi[d] + r) - lo[d] + 1;
  }
  const auto shell =
    GrowTissueShell(lab, n, lo, m, spacing, shellMM, [](spinereg::LabelPixelType l) { return l != 0; });
  for (size_t b = 0; b < shell.size(); ++b)
  {
    if (shell[b])
    {
      const long c[3] = { static_cast<long>(b % m[0]) + lo[0],
                          static_cast<long>((b / m[0]) % m[1]) + lo[1],
                          static_cast<long>(b / (m[0] * m[1])) + lo[2] };
      known[static_cast<size_t>(c[0]) + n[0] * (c[1] + n[1] * static_cast<size_t>(c[2]))] = 0;
    }
  }
  return known;
}

/** Onion-peel inpainting: every voxel of `data` (size n, ITK order) that is
 * not `known` takes the mean of its 6-neighbours that are known (from the
 * start, or filled by an earlier layer), layer by layer from the unknown
 * regions' borders inwards; voxels no layer reaches keep their
 * value. Each layer reads only earlier layers, so the result does not depend
 * on the order of the voxels. */
void
InpaintVoxels(std::vector<float> & data, std::vector<unsigned char> known, const long * n)
{
  const size_t        nv = data.size();
  const long          st[3] = { 1, n[0], n[0] * n[1] };
  std::vector<size_t> open;
  for (size_t v = 0; v < nv; ++v)
  {
    if (!known[v])
    {
      open.push_back(v);
    }
  }
  std::vector<std::pair<size_t, float>> layer;
  std::vector<size_t>                   still;
  while (!open.empty())
  {
    layer.clear();
    still.clear();
    for (const size_t v : open)
    {
      const long c[3] = { static_cast<long>(v % n[0]),
                          static_cast<long>((v / n[0]) % n[1]),
                          static_cast<long>(v / (n[0] * n[1])) };
      double     sum = 0.0;
      int        count = 0;
      for (int d = 0; d < 3; ++d)
      {
        if (c[d] > 0 && known[v - st[d]])
        {
          sum += data[v - st[d]];
          ++count;
        }
        if (c[d] + 1 < n[d] && known[v + st[d]])
        {
          sum += data[v + st[d]];
          ++count;
        }
      }
      if (count > 0)
      {
        layer.emplace_back(v, static_cast<float>(sum / count));
      }
      else
      {
        still.push_back(v);
      }
    }
    if (layer.empty())
    {
      break;
    }
    for (const auto & e : layer)
    {
      data[e.first] = e.second;
      known[e.first] = 1;
    }
    open.swap(still);
  }
}

/** Edge-clamped trilinear sample of a buffer of size n at continuous index
 * (x, y, z). With `opaque` (one flag per interpolation cell, indexed as the
 * buffer by the cell's lowest corner): false, without sampling, where every
 * corner of the cell is transparent. */
inline bool
Trilinear(const float * buf, const unsigned char * opaque, const long * n, double x, double y, double z, float & out)
{
  x = std::min(std::max(x, 0.0), double(n[0] - 1));
  y = std::min(std::max(y, 0.0), double(n[1] - 1));
  z = std::min(std::max(z, 0.0), double(n[2] - 1));
  const long   i = std::min(static_cast<long>(x), n[0] - 2);
  const long   j = std::min(static_cast<long>(y), n[1] - 2);
  const long   k = std::min(static_cast<long>(z), n[2] - 2);
  const long   s1 = n[0], s2 = n[0] * n[1];
  const size_t c = static_cast<size_t>(i + j * s1 + k * s2);
  if (opaque && !opaque[c])
  {
    return false;
  }
  const double  fx = x - i, fy = y - j, fz = z - k;
  const float * p = buf + c;
  const double  a00 = p[0] + fx * (p[1] - p[0]);
  const double  a10 = p[s1] + fx * (p[s1 + 1] - p[s1]);
  const double  a01 = p[s2] + fx * (p[s2 + 1] - p[s2]);
  const double  a11 = p[s1 + s2] + fx * (p[s1 + s2 + 1] - p[s1 + s2]);
  const double  b0 = a00 + fy * (a10 - a00);
  const double  b1 = a01 + fy * (a11 - a01);
  out = static_cast<float>(b0 + fz * (b1 - b0));
  return true;
}

/** Per interpolation cell of a sub-volume (size n, indexed by its lowest
 * corner): 1 if any of its 8 corners is not transparent. */
std::vector<unsigned char>
OpaqueCells(const std::vector<float> & data, const long * n)
{
  std::vector<unsigned char> cells(data.size(), 0);
  const long                 s1 = n[0], s2 = n[0] * n[1];
  for (long k = 0; k + 1 < n[2]; ++k)
  {
    for (long j = 0; j + 1 < n[1]; ++j)
    {
      for (long i = 0; i + 1 < n[0]; ++i)
      {
        const float * p = data.data() + i + j * s1 + k * s2;
        cells[i + j * s1 + k * s2] = p[0] != kTransparent || p[1] != kTransparent || p[s1] != kTransparent ||
                                     p[s1 + 1] != kTransparent || p[s2] != kTransparent || p[s2 + 1] != kTransparent ||
                                     p[s1 + s2] != kTransparent || p[s1 + s2 + 1] != kTransparent;
      }
    }
  }
  return cells;
}
} // namespace

VertebraCompositingFilter::VertebraCompositingFilter()
{
  m_OutputOrigin.Fill(0.0);
  m_OutputSpacing.Fill(1.0);
  m_OutputDirection.SetIdentity();
  this->SetNumberOfRequiredInputs(1);
  this->AddRequiredInputName("LabelImage");
}

void
VertebraCompositingFilter::SetOutputGrid(const ImageBase<3>::SizeType &      size,
                                         const ImageBase<3>::PointType &     origin,
                                         const ImageBase<3>::SpacingType &   spacing,
                                         const ImageBase<3>::DirectionType & direction)
{
  m_OutputSize = size;
  m_OutputOrigin = origin;
  m_OutputSpacing = spacing;
  m_OutputDirection = direction;
  m_Prepared = false;
  this->Modified();
}

void
VertebraCompositingFilter::SetOutputGridFromImage(const ImageBase<3> * reference)
{
  if (!reference)
  {
    itkExceptionMacro(<< "compositing: null reference image for the output grid");
  }
  const auto              region = reference->GetLargestPossibleRegion();
  ImageBase<3>::PointType origin;
  reference->TransformIndexToPhysicalPoint(region.GetIndex(), origin);
  SetOutputGrid(region.GetSize(), origin, reference->GetSpacing(), reference->GetDirection());
}

void
VertebraCompositingFilter::Prepare()
{
  m_Prepared = false;
  const CTImageType *    ct = this->GetInput();
  const LabelImageType * labels = this->GetLabelImage();
  if (!ct)
  {
    itkExceptionMacro(<< "compositing: no CT set");
  }
  if (!labels)
  {
    itkExceptionMacro(<< "compositing: no label map set");
  }
  if (!m_Parameterization || m_Parameterization->GetNumberOfBlocks() == 0)
  {
    itkExceptionMacro(<< "compositing: no per-vertebra blocks set");
  }
  spinereg::CheckImageIsUsable(ct, "CT");
  spinereg::CheckLabelMapMatches(ct, labels);
  if (ct->GetBufferedRegion() != ct->GetLargestPossibleRegion() ||
      labels->GetBufferedRegion() != labels->GetLargestPossibleRegion())
  {
    itkExceptionMacro(<< "compositing: the CT and the label map must be fully buffered");
  }
  const auto ctSize = ct->GetBufferedRegion().GetSize();
  for (unsigned d = 0; d < 3; ++d)
  {
    m_CTSize[d] = static_cast<long>(ctSize[d]);
    if (m_CTSize[d] < 2)
    {
      itkExceptionMacro(<< "compositing: the CT needs at least 2 voxels along every axis");
    }
    if (m_OutputSize[d] == 0)
    {
      itkExceptionMacro(<< "compositing: the output grid is empty (set it with SetOutputGrid)");
    }
    if (!(m_OutputSpacing[d] > 0.0) || !std::isfinite(m_OutputSpacing[d]))
    {
      itkExceptionMacro(<< "compositing: the output grid spacing must be positive");
    }
  }
  spinereg::IndexToPhysicalMatrix(ct->GetDirection(), ct->GetSpacing(), m_CTIndexToPhysical);
  if (!Inverse3(m_CTIndexToPhysical, m_CTPhysicalToIndex))
  {
    itkExceptionMacro(<< "compositing: the CT direction is singular");
  }
  double gridInv[9];
  spinereg::IndexToPhysicalMatrix(m_OutputDirection, m_OutputSpacing, m_GridIndexToPhysical);
  if (!Inverse3(m_GridIndexToPhysical, gridInv))
  {
    itkExceptionMacro(<< "compositing: the output grid direction is singular");
  }
  {
    ImageBase<3>::PointType o;
    ct->TransformIndexToPhysicalPoint(ct->GetBufferedRegion().GetIndex(), o);
    for (unsigned d = 0; d < 3; ++d)
    {
      m_CTOrigin[d] = o[d];
    }
  }

  // Boxes: each block's label bounding box, grown by the margin, at least 2 voxels per axis.
  const auto                       infos = spinereg::ComputeLabelInfo(labels);
  const auto                       index0 = ct->GetBufferedRegion().GetIndex();
  auto                             subs = std::make_shared<std::vector<SubVolume>>();
  const unsigned                   nb = m_Parameterization->GetNumberOfBlocks();
  const spinereg::LabelPixelType * lab = labels->GetBufferPointer();
  const float *                    h = ct->GetBufferPointer();
  std::vector<float>               soft;
  const long                       n0 = m_CTSize[0], n1 = m_CTSize[1];
  for (unsigned b = 0; b < nb; ++b)
  {
    const int label = m_Parameterization->GetLabel(b);
    auto      it =
      std::find_if(infos.begin(), infos.end(), [label](const spinereg::LabelInfo & i) { return i.Label == label; });
    if (it == infos.end())
    {
      itkExceptionMacro(<< "compositing: vertebra label " << label << " is not in the label map");
    }
    SubVolume s;
    s.Label = label;
    for (unsigned d = 0; d < 3; ++d)
    {
      const long m = static_cast<long>(std::ceil(std::max(0.0, m_BoxMarginMM) / ct->GetSpacing()[d]));
      long       lo = std::max(0L, static_cast<long>(it->LowerIndex[d] - index0[d]) - m);
      long       hi = std::min(m_CTSize[d] - 1, static_cast<long>(it->UpperIndex[d] - index0[d]) + m);
      if (hi - lo < 1)
      {
        if (hi + 1 < m_CTSize[d])
        {
          ++hi;
        }
        else
        {
          --lo;
        }
      }
      s.Lower[d] = lo;
      s.Size[d] = hi - lo + 1;
    }
    s.Data.resize(static_cast<size_t>(s.Size[0]) * s.Size[1] * s.Size[2]);
    subs->push_back(std::move(s));
  }
  // Fill value: the soft tissue of the boxes.
  m_EffectiveFillValue = m_FillValue;
  if (m_AutomaticFillValue)
  {
    for (const auto & s : *subs)
    {
      for (long k = 0; k < s.Size[2]; ++k)
      {
        for (long j = 0; j < s.Size[1]; ++j)
        {
          const size_t base = static_cast<size_t>(s.Lower[0]) + n0 * (s.Lower[1] + j + n1 * (s.Lower[2] + k));
          for (long i = 0; i < s.Size[0]; ++i)
          {
            const float v = h[base + i];
            if (lab[base + i] == 0 && v >= -300.0f && v <= 300.0f)
            {
              soft.push_back(v);
            }
          }
        }
      }
    }
    if (!soft.empty())
    {
      auto mid = soft.begin() + soft.size() / 2;
      std::nth_element(soft.begin(), mid, soft.end());
      m_EffectiveFillValue = *mid;
    }
  }
  const float fill = static_cast<float>(m_EffectiveFillValue);
  const bool  background = m_BackgroundTransform.IsNotNull();
  m_Background.reset();
  m_BackgroundOnGrid.reset();
  if (background)
  {
    auto bg = std::make_shared<SubVolume>();
    for (unsigned d = 0; d < 3; ++d)
    {
      bg->Size[d] = m_CTSize[d];
    }
    const size_t nv = static_cast<size_t>(m_CTSize[0]) * m_CTSize[1] * m_CTSize[2];
    bg->Data.resize(nv);
    for (size_t v = 0; v < nv; ++v)
    {
      bg->Data[v] = lab[v] != 0 ? fill : h[v];
    }
    if (m_InpaintBackground)
    {
      // The labels' bounding box, for the shell's growth.
      long labelsLo[3] = { m_CTSize[0], m_CTSize[1], m_CTSize[2] }, labelsHi[3] = { -1, -1, -1 };
      for (const auto & info : infos)
      {
        for (unsigned d = 0; d < 3; ++d)
        {
          labelsLo[d] = std::min(labelsLo[d], static_cast<long>(info.LowerIndex[d] - index0[d]));
          labelsHi[d] = std::max(labelsHi[d], static_cast<long>(info.UpperIndex[d] - index0[d]));
        }
      }
      InpaintVoxels(bg->Data,
                    BackgroundKnownVoxels(lab, m_CTSize, ct->GetSpacing(), m_TissueShellMM, labelsLo, labelsHi),
                    m_CTSize);
    }
    m_Background = bg;
    // The background does not move with the blocks: sample it once, here.
    auto         cache = std::make_shared<BackgroundOnGrid>();
    const long   g0 = m_OutputSize[0], g1 = m_OutputSize[1], g2 = m_OutputSize[2];
    const size_t ng = static_cast<size_t>(g0) * g1 * g2;
    GridToCTIndexMap(m_BackgroundTransform, cache->Map);
    cache->HU.resize(ng);
    cache->Overlap.resize(ng);
    // A cache for every later Composite(), not an update's output region: the threader, by row.
    this->GetMultiThreader()->ParallelizeArray(
      0,
      static_cast<SizeValueType>(g1 * g2),
      [&](SizeValueType r) {
        const size_t row0 = static_cast<size_t>(r) * g0;
        SampleBackgroundRow(cache->Map,
                            static_cast<long>(r) % g1,
                            static_cast<long>(r) / g1,
                            0,
                            g0,
                            cache->HU.data() + row0,
                            cache->Overlap.data() + row0);
      },
      nullptr);
    m_BackgroundOnGrid = cache;
  }
  const bool shell = background && m_TissueShellMM > 0.0;
  for (auto & s : *subs)
  {
    // With a background and a tissue shell: the box voxels the block carries (its label, then
    // unlabelled voxels grown from it by 6-neighbour steps of at most TissueShellMM).
    std::vector<unsigned char> carried;
    if (shell)
    {
      const int label = s.Label;
      carried = GrowTissueShell(
        lab, m_CTSize, s.Lower, s.Size, ct->GetSpacing(), m_TissueShellMM, [label](spinereg::LabelPixelType l) {
          return static_cast<int>(l) == label;
        });
    }
    for (long k = 0; k < s.Size[2]; ++k)
    {
      for (long j = 0; j < s.Size[1]; ++j)
      {
        const size_t base = static_cast<size_t>(s.Lower[0]) + n0 * (s.Lower[1] + j + n1 * (s.Lower[2] + k));
        float *      out = s.Data.data() + s.Size[0] * (j + s.Size[1] * k);
        for (long i = 0; i < s.Size[0]; ++i)
        {
          const auto l = lab[base + i];
          if (background)
          {
            // Only the vertebra's own voxels (and its tissue shell); the rest shows the background.
            const bool own = carried.empty() ? static_cast<int>(l) == s.Label
                                             : carried[static_cast<size_t>(i + s.Size[0] * (j + s.Size[1] * k))] != 0;
            out[i] = own ? h[base + i] : kTransparent;
          }
          else
          {
            out[i] = (l != 0 && static_cast<int>(l) != s.Label) ? fill : h[base + i];
          }
        }
      }
    }
    if (background)
    {
      s.Opaque = OpaqueCells(s.Data, s.Size);
    }
  }
  m_SubVolumes = subs;
  m_Prepared = true;
  m_PreparedTime = this->GetMTime();
}

void
VertebraCompositingFilter::GridToCTIndexMap(const RigidTransformType * t, double * c0) const
{
  double A[9], tmp[9];
  for (int i = 0; i < 3; ++i)
  {
    for (int j = 0; j < 3; ++j)
    {
      A[3 * i + j] = t->GetMatrix()(i, j);
    }
  }
  const auto off = t->GetOffset();
  double     v[3];
  for (int i = 0; i < 3; ++i)
  {
    v[i] = off[i] - m_CTOrigin[i];
    for (int j = 0; j < 3; ++j)
    {
      v[i] += A[3 * i + j] * m_OutputOrigin[j];
    }
  }
  double * M = c0 + 3;
  for (int i = 0; i < 3; ++i)
  {
    c0[i] = 0.0;
    for (int j = 0; j < 3; ++j)
    {
      c0[i] += m_CTPhysicalToIndex[3 * i + j] * v[j];
    }
  }
  for (int i = 0; i < 3; ++i)
  {
    for (int j = 0; j < 3; ++j)
    {
      tmp[3 * i + j] = 0.0;
      for (int k = 0; k < 3; ++k)
      {
        tmp[3 * i + j] += A[3 * i + k] * m_GridIndexToPhysical[3 * k + j];
      }
    }
  }
  for (int i = 0; i < 3; ++i)
  {
    for (int j = 0; j < 3; ++j)
    {
      M[3 * i + j] = 0.0;
      for (int k = 0; k < 3; ++k)
      {
        M[3 * i + j] += m_CTPhysicalToIndex[3 * i + k] * tmp[3 * k + j];
      }
    }
  }
}

void
VertebraCompositingFilter::SampleBackgroundRow(const double *  map,
                                               long            i1,
                                               long            i2,
                                               long            lo,
                                               long            hi,
                                               float *         h,
                                               unsigned char * ov) const
{
  const float fill = static_cast<float>(m_EffectiveFillValue);
  std::fill(h + lo, h + hi, fill);
  if (ov)
  {
    std::fill(ov + lo, ov + hi, static_cast<unsigned char>(0));
  }
  const double ctHi[3] = { m_CTSize[0] - 0.5, m_CTSize[1] - 0.5, m_CTSize[2] - 0.5 };
  double       s[3], m[3];
  for (int d = 0; d < 3; ++d)
  {
    s[d] = map[d] + map[3 + 3 * d + 1] * i1 + map[3 + 3 * d + 2] * i2;
    m[d] = map[3 + 3 * d];
  }
  long a0, a1;
  if (!LineBoxInterval(s, m, ctHi, lo, hi, a0, a1))
  {
    return;
  }
  for (long i = a0; i < a1; ++i)
  {
    const double x = s[0] + m[0] * i, y = s[1] + m[1] * i, z = s[2] + m[2] * i;
    if (Inside(x, y, z, ctHi))
    {
      Trilinear(m_Background->Data.data(), nullptr, m_Background->Size, x, y, z, h[i]);
      if (ov)
      {
        ov[i] = 1;
      }
    }
  }
}

void
VertebraCompositingFilter::Composite(const std::vector<const RigidTransformType *> & transforms,
                                     float *                                         hu,
                                     unsigned char *                                 overlap,
                                     const RowRangeFunctionType &                    rowRange,
                                     MultiThreaderBase *                             threader) const
{
  CompositeInParallel(transforms, hu, overlap, rowRange, threader, BlockSelection());
}

void
VertebraCompositingFilter::CheckOneBlockSelection(unsigned block, size_t blocks, const char * what) const
{
  // Composing one block apart from the others is exact with a background only (see AddBlock).
  if (!m_BackgroundTransform)
  {
    itkExceptionMacro(<< "compositing: a block to " << what << " on its own needs a background transform");
  }
  if (block >= blocks)
  {
    itkExceptionMacro(<< "compositing: no block " << block << " of " << blocks << " to " << what);
  }
}

void
VertebraCompositingFilter::CompositeWithout(unsigned                                        excluded,
                                            const std::vector<const RigidTransformType *> & transforms,
                                            float *                                         hu,
                                            unsigned char *                                 overlap,
                                            const RowRangeFunctionType &                    rowRange,
                                            MultiThreaderBase *                             threader) const
{
  CheckOneBlockSelection(excluded, transforms.size(), "leave out");
  BlockSelection selection;
  selection.Excluded = static_cast<long>(excluded);
  CompositeInParallel(transforms, hu, overlap, rowRange, threader, selection);
}

void
VertebraCompositingFilter::AddBlock(unsigned                                        block,
                                    const std::vector<const RigidTransformType *> & transforms,
                                    float *                                         hu,
                                    unsigned char *                                 overlap,
                                    const RowRangeFunctionType &                    rowRange,
                                    MultiThreaderBase *                             threader,
                                    long                                            changed[6]) const
{
  CheckOneBlockSelection(block, transforms.size(), "add");
  const size_t     rows = static_cast<size_t>(m_OutputSize[1]) * m_OutputSize[2];
  std::vector<int> lo(rows, 0), hi(rows, 0);
  BlockSelection   selection;
  selection.Only = static_cast<long>(block);
  selection.ReachedLo = lo.data();
  selection.ReachedHi = hi.data();
  CompositeInParallel(transforms, hu, overlap, rowRange, threader, selection);
  // The box of the rows' reached voxels.
  const long n1 = m_OutputSize[1];
  changed[0] = changed[1] = changed[2] = std::numeric_limits<long>::max();
  changed[3] = changed[4] = changed[5] = std::numeric_limits<long>::min();
  for (size_t r = 0; r < rows; ++r)
  {
    if (lo[r] < hi[r])
    {
      const long i[3] = { lo[r], static_cast<long>(r) % n1, static_cast<long>(r) / n1 };
      const long e[3] = { hi[r], i[1] + 1, i[2] + 1 };
      for (unsigned d = 0; d < 3; ++d)
      {
        changed[d] = std::min(changed[d], i[d]);
        changed[3 + d] = std::max(changed[3 + d], e[d]);
      }
    }
  }
  if (changed[0] > changed[3])
  {
    std::fill(changed, changed + 6, 0L);
  }
}

void
VertebraCompositingFilter::CompositeInParallel(const std::vector<const RigidTransformType *> & transforms,
                                               float *                                         hu,
                                               unsigned char *                                 overlap,
                                               const RowRangeFunctionType &                    rowRange,
                                               MultiThreaderBase *                             threader,
                                               const BlockSelection &                          selection) const
{
  MultiThreaderBase::Pointer local;
  if (!threader)
  {
    local = MultiThreaderBase::New();
    threader = local;
  }
  const long n0 = m_OutputSize[0], n1 = m_OutputSize[1], n2 = m_OutputSize[2];
  CompositeRows(transforms, hu, overlap, selection, [&](const RowFunctionType & row) {
    threader->ParallelizeArray(
      0,
      static_cast<SizeValueType>(n1 * n2),
      [&](SizeValueType r) {
        int lo = 0, hi = static_cast<int>(n0);
        if (rowRange)
        {
          rowRange(r, lo, hi);
          lo = std::max(lo, 0);
          hi = std::min(hi, static_cast<int>(n0));
        }
        if (lo < hi)
        {
          row(r, lo, hi);
        }
      },
      nullptr);
  });
}

void
VertebraCompositingFilter::CompositeRows(const std::vector<const RigidTransformType *> &      transforms,
                                         float *                                              hu,
                                         unsigned char *                                      overlap,
                                         const BlockSelection &                               selection,
                                         const std::function<void(const RowFunctionType &)> & runRows) const
{
  if (!m_Prepared || !m_SubVolumes)
  {
    itkExceptionMacro(<< "compositing: Prepare() has not been called (or failed)");
  }
  const auto & subs = *m_SubVolumes;
  if (transforms.size() != subs.size())
  {
    itkExceptionMacro(<< "compositing: " << transforms.size() << " transforms for " << subs.size()
                      << " vertebra sub-volumes");
  }
  if (!hu)
  {
    itkExceptionMacro(<< "compositing: no output buffer");
  }
  const size_t        nb = subs.size();
  std::vector<double> maps(12 * nb);
  for (size_t b = 0; b < nb; ++b)
  {
    const RigidTransformType * t = transforms[b];
    if (!t)
    {
      itkExceptionMacro(<< "compositing: null transform for block " << b);
    }
    GridToCTIndexMap(t, maps.data() + 12 * b);
  }
  const SubVolume * bg = m_Background.get();
  if (m_BackgroundTransform && !bg)
  {
    itkExceptionMacro(<< "compositing: the background transform was set after Prepare()");
  }
  double bgMap[12];
  if (bg)
  {
    GridToCTIndexMap(m_BackgroundTransform, bgMap);
  }
  // The background as sampled at Prepare(), unless its transform has changed since.
  const BackgroundOnGrid * bgCache = bg && m_BackgroundOnGrid && std::equal(bgMap, bgMap + 12, m_BackgroundOnGrid->Map)
                                       ? m_BackgroundOnGrid.get()
                                       : nullptr;
  const long               n0 = m_OutputSize[0], n1 = m_OutputSize[1];
  const float              fill = static_cast<float>(m_EffectiveFillValue);
  const double             ctHi[3] = { m_CTSize[0] - 0.5, m_CTSize[1] - 0.5, m_CTSize[2] - 0.5 };
  runRows([&](SizeValueType r, int lo, int hi) {
    const long      i1 = static_cast<long>(r) % n1, i2 = static_cast<long>(r) / n1;
    float *         h = hu + static_cast<size_t>(r) * n0;
    unsigned char * ov = overlap ? overlap + static_cast<size_t>(r) * n0 : nullptr;
    // Without a background, the voxels a block has reached (the first one
    // sets the value); with one, every voxel takes part in the maximum,
    // starting from the background (or the fill).
    char * covered = nullptr;
    if (!bg)
    {
      thread_local std::vector<char> reached;
      reached.assign(static_cast<size_t>(n0), 0);
      covered = reached.data();
    }
    if (selection.ReachedLo)
    {
      selection.ReachedLo[r] = selection.ReachedHi[r] = 0;
    }
    if (selection.Only >= 0)
    {
      // Added to a composite that left the block out: the row is there already.
    }
    else if (bgCache)
    {
      const size_t row0 = static_cast<size_t>(r) * n0;
      std::copy(bgCache->HU.begin() + row0 + lo, bgCache->HU.begin() + row0 + hi, h + lo);
      if (ov)
      {
        std::copy(bgCache->Overlap.begin() + row0 + lo, bgCache->Overlap.begin() + row0 + hi, ov + lo);
      }
    }
    else if (bg)
    {
      SampleBackgroundRow(bgMap, i1, i2, lo, hi, h, ov);
    }
    else
    {
      std::fill(h + lo, h + hi, fill);
      if (ov)
      {
        std::fill(ov + lo, ov + hi, static_cast<unsigned char>(0));
      }
    }
    for (size_t b = 0; b < nb; ++b)
    {
      if (static_cast<long>(b) == selection.Excluded || (selection.Only >= 0 && static_cast<long>(b) != selection.Only))
      {
        continue;
      }
      const double *        c0 = maps.data() + 12 * b;
      const double *        M = c0 + 3;
      const SubVolume &     sv = subs[b];
      const unsigned char * opaque = sv.Opaque.empty() ? nullptr : sv.Opaque.data();
      double                s[3], m[3];
      for (int d = 0; d < 3; ++d)
      {
        s[d] = c0[d] + M[3 * d + 1] * i1 + M[3 * d + 2] * i2;
        m[d] = M[3 * d];
      }
      long a0, a1;
      // Without a background, a voxel overlaps where any block maps it into
      // the CT; with one, the background's coverage (fixed while the blocks
      // move) and the voxels where a block's own bone wins (below).
      if (ov && !bg && LineBoxInterval(s, m, ctHi, lo, hi, a0, a1))
      {
        for (long i = a0; i < a1; ++i)
        {
          if (Inside(s[0] + m[0] * i, s[1] + m[1] * i, s[2] + m[2] * i, ctHi))
          {
            ov[i] = 1;
          }
        }
      }
      const double ss[3] = { s[0] - sv.Lower[0], s[1] - sv.Lower[1], s[2] - sv.Lower[2] };
      const double bhi[3] = { sv.Size[0] - 0.5, sv.Size[1] - 0.5, sv.Size[2] - 0.5 };
      if (!LineBoxInterval(ss, m, bhi, lo, hi, a0, a1))
      {
        continue;
      }
      if (selection.ReachedLo)
      {
        selection.ReachedLo[r] = static_cast<int>(a0);
        selection.ReachedHi[r] = static_cast<int>(a1);
      }
      for (long i = a0; i < a1; ++i)
      {
        const double x = ss[0] + m[0] * i, y = ss[1] + m[1] * i, z = ss[2] + m[2] * i;
        if (!Inside(x, y, z, bhi))
        {
          continue;
        }
        float v;
        if (!Trilinear(sv.Data.data(), opaque, sv.Size, x, y, z, v))
        {
          continue; // transparent: loses every maximum
        }
        if (covered && !covered[i])
        {
          h[i] = v;
          covered[i] = 1;
        }
        else if (v > h[i])
        {
          h[i] = v;
          if (ov && bg)
          {
            ov[i] = 1;
          }
        }
      }
    }
  });
}

void
VertebraCompositingFilter::GenerateOutputInformation()
{
  CTImageType * out = this->GetOutput();
  if (!out)
  {
    return;
  }
  CTImageType::RegionType region;
  region.SetSize(m_OutputSize);
  out->SetLargestPossibleRegion(region);
  out->SetOrigin(m_OutputOrigin);
  out->SetSpacing(m_OutputSpacing);
  out->SetDirection(m_OutputDirection);
}

void
VertebraCompositingFilter::GenerateInputRequestedRegion()
{
  Superclass::GenerateInputRequestedRegion();
  auto * ct = const_cast<CTImageType *>(this->GetInput());
  if (ct)
  {
    ct->SetRequestedRegionToLargestPossibleRegion();
  }
  auto * labels = const_cast<LabelImageType *>(this->GetLabelImage());
  if (labels)
  {
    labels->SetRequestedRegionToLargestPossibleRegion();
  }
}

void
VertebraCompositingFilter::EnlargeOutputRequestedRegion(DataObject * output)
{
  // Whole: the overlap image beside it is, and the rows index the whole grid.
  Superclass::EnlargeOutputRequestedRegion(output);
  output->SetRequestedRegionToLargestPossibleRegion();
}

void
VertebraCompositingFilter::BeforeThreadedGenerateData()
{
  Prepare();
  const CTImageType * out = this->GetOutput();
  m_OverlapImage = OverlapImageType::New();
  m_OverlapImage->CopyInformation(out);
  m_OverlapImage->SetRegions(out->GetLargestPossibleRegion());
  m_OverlapImage->Allocate();
  m_Transforms.clear();
  for (unsigned b = 0; b < m_Parameterization->GetNumberOfBlocks(); ++b)
  {
    m_Transforms.push_back(m_Parameterization->GetTransform(b));
  }
}

void
VertebraCompositingFilter::DynamicThreadedGenerateData(const OutputImageRegionType & outputRegionForThread)
{
  const auto start = outputRegionForThread.GetIndex();
  const auto size = outputRegionForThread.GetSize();
  const long n1 = m_OutputSize[1];
  CompositeRows(m_Transforms,
                this->GetOutput()->GetBufferPointer(),
                m_OverlapImage->GetBufferPointer(),
                BlockSelection(),
                [&](const RowFunctionType & row) {
                  for (long i2 = start[2]; i2 < start[2] + static_cast<long>(size[2]); ++i2)
                  {
                    for (long i1 = start[1]; i1 < start[1] + static_cast<long>(size[1]); ++i1)
                    {
                      row(static_cast<SizeValueType>(i1 + n1 * i2),
                          static_cast<int>(start[0]),
                          static_cast<int>(start[0] + static_cast<long>(size[0])));
                    }
                  }
                });
}

void
VertebraCompositingFilter::PrintSelf(std::ostream & os, Indent indent) const
{
  Superclass::PrintSelf(os, indent);
  os << indent << "OutputSize: " << m_OutputSize << std::endl;
  os << indent << "OutputOrigin: " << m_OutputOrigin << std::endl;
  os << indent << "OutputSpacing: " << m_OutputSpacing << std::endl;
  os << indent << "BoxMarginMM: " << m_BoxMarginMM << std::endl;
  os << indent << "FillValue: " << m_FillValue << std::endl;
  os << indent << "TissueShellMM: " << m_TissueShellMM << std::endl;
  os << indent << "AutomaticFillValue: " << m_AutomaticFillValue << std::endl;
  os << indent << "EffectiveFillValue: " << m_EffectiveFillValue << std::endl;
  os << indent << "Parameterization: " << m_Parameterization.GetPointer() << std::endl;
  os << indent << "BackgroundTransform: " << m_BackgroundTransform.GetPointer() << std::endl;
  os << indent << "InpaintBackground: " << m_InpaintBackground << std::endl;
}
} // namespace itk
