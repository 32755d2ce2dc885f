/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkSpineRegUltrasoundRegistration.h"

#include "itkCMAEvolutionStrategyOptimizerv4.h"
#include "itkLC2Metric.h"
#include "itkThreadPoolPopulationEvaluator.h"
#include "itkNormalVariateGenerator.h"
#include "itkOnePlusOneEvolutionaryOptimizerv4.h"
#include "itkSpineRegIO.h"
#include "itkSpineRegLabelUtilities.h"
#include "itkSpineRegRigidPose.h"
#include "itkSmoothingRecursiveGaussianImageFilter.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <sstream>
#include <type_traits>

namespace itk
{
namespace spinereg
{
CTImageType::Pointer
ReplaceOutsideAirWithCouplingGel(const CTImageType * ct, double airThresholdHU, double gelHU, SizeValueType * replaced)
{
  if (!ct)
  {
    itkGenericExceptionMacro(<< "coupling gel: no CT");
  }
  if (!std::isfinite(airThresholdHU) || !std::isfinite(gelHU))
  {
    itkGenericExceptionMacro(<< "coupling gel: the air threshold and the gel HU must be finite; got " << airThresholdHU
                             << " and " << gelHU);
  }
  CheckImageIsUsable(ct, "CT");
  if (ct->GetBufferedRegion() != ct->GetLargestPossibleRegion())
  {
    itkGenericExceptionMacro(<< "coupling gel: the CT must be fully buffered");
  }
  auto out = CTImageType::New();
  out->CopyInformation(ct);
  out->SetRegions(ct->GetLargestPossibleRegion());
  out->Allocate();
  const auto    size = ct->GetLargestPossibleRegion().GetSize();
  const long    n0 = static_cast<long>(size[0]), n1 = static_cast<long>(size[1]), n2 = static_cast<long>(size[2]);
  const size_t  nv = static_cast<size_t>(n0) * n1 * n2;
  const float * in = ct->GetBufferPointer();
  float *       o = out->GetBufferPointer();
  std::copy(in, in + nv, o);
  const float         threshold = static_cast<float>(airThresholdHU);
  const float         gel = static_cast<float>(gelHU);
  std::vector<char>   seen(nv, 0);
  std::vector<size_t> queue;
  auto                push = [&](size_t v) {
    if (!seen[v] && in[v] < threshold)
    {
      seen[v] = 1;
      queue.push_back(v);
    }
  };
  // Seeds: the air on the grid's six faces.
  for (long k = 0; k < n2; ++k)
  {
    for (long j = 0; j < n1; ++j)
    {
      const size_t row = static_cast<size_t>(n0) * (j + n1 * k);
      if (k == 0 || k == n2 - 1 || j == 0 || j == n1 - 1)
      {
        for (long i = 0; i < n0; ++i)
        {
          push(row + i);
        }
      }
      else
      {
        push(row);
        push(row + n0 - 1);
      }
    }
  }
  SizeValueType count = 0;
  while (!queue.empty())
  {
    const size_t v = queue.back();
    queue.pop_back();
    o[v] = gel;
    ++count;
    const long i = static_cast<long>(v % n0), j = static_cast<long>((v / n0) % n1),
               k = static_cast<long>(v / (n0 * n1));
    if (i > 0)
      push(v - 1);
    if (i + 1 < n0)
      push(v + 1);
    if (j > 0)
      push(v - n0);
    if (j + 1 < n1)
      push(v + n0);
    if (k > 0)
      push(v - static_cast<size_t>(n0) * n1);
    if (k + 1 < n2)
      push(v + static_cast<size_t>(n0) * n1);
  }
  if (replaced)
  {
    *replaced = count;
  }
  return out;
}

UltrasoundMaskImageType::Pointer
MakeUltrasoundFieldOfViewMask(const UltrasoundImageType * us)
{
  if (!us)
  {
    itkGenericExceptionMacro(<< "ultrasound field of view: the ultrasound volume is null");
  }
  auto mask = UltrasoundMaskImageType::New();
  mask->CopyInformation(us);
  mask->SetRegions(us->GetBufferedRegion());
  mask->Allocate();
  const float *       u = us->GetBufferPointer();
  unsigned char *     m = mask->GetBufferPointer();
  const SizeValueType n = us->GetBufferedRegion().GetNumberOfPixels();
  SizeValueType       inside = 0;
  for (SizeValueType v = 0; v < n; ++v)
  {
    m[v] = (u[v] != 0.0f && std::isfinite(u[v])) ? 1 : 0;
    inside += m[v];
  }
  if (inside == 0)
  {
    itkGenericExceptionMacro(<< "ultrasound field of view: every voxel of the ultrasound volume is zero");
  }
  return mask;
}

Point<double, 3>
ComputeFieldOfViewCentroid(const UltrasoundImageType * us, const UltrasoundMaskImageType * mask)
{
  const auto            region = us->GetLargestPossibleRegion();
  const auto            size = region.GetSize();
  double                acc[3] = { 0.0, 0.0, 0.0 }, n = 0.0;
  const unsigned char * m = mask ? mask->GetBufferPointer() : nullptr;
  SizeValueType         v = 0;
  for (SizeValueType k = 0; k < size[2]; ++k)
  {
    for (SizeValueType j = 0; j < size[1]; ++j)
    {
      for (SizeValueType i = 0; i < size[0]; ++i, ++v)
      {
        if (!m || m[v])
        {
          acc[0] += static_cast<double>(i);
          acc[1] += static_cast<double>(j);
          acc[2] += static_cast<double>(k);
          n += 1.0;
        }
      }
    }
  }
  if (!(n > 0.0))
  {
    itkGenericExceptionMacro(<< "ultrasound field of view: the mask selects no voxel");
  }
  ContinuousIndex<double, 3> ci;
  for (unsigned d = 0; d < 3; ++d)
  {
    ci[d] = region.GetIndex()[d] + acc[d] / n;
  }
  Point<double, 3> c;
  us->TransformContinuousIndexToPhysicalPoint(ci, c);
  return c;
}

CTImageType::Pointer
CropCTToUltrasound(const CTImageType *             ct,
                   const UltrasoundImageType *     us,
                   const UltrasoundMaskImageType * mask,
                   const Transform<double, 3, 3> * transform,
                   double                          marginMM)
{
  if (!ct || !us || !transform)
  {
    itkGenericExceptionMacro(<< "CropCTToUltrasound: the CT, the ultrasound volume and a transform are required");
  }
  // Bounding box (ultrasound index space) of the field of view.
  const auto            region = us->GetLargestPossibleRegion();
  const auto            size = region.GetSize();
  long                  lo[3] = { long(size[0]), long(size[1]), long(size[2]) }, hi[3] = { -1, -1, -1 };
  const unsigned char * m = mask ? mask->GetBufferPointer() : nullptr;
  SizeValueType         v = 0;
  for (long k = 0; k < long(size[2]); ++k)
  {
    for (long j = 0; j < long(size[1]); ++j)
    {
      for (long i = 0; i < long(size[0]); ++i, ++v)
      {
        if (!m || m[v])
        {
          lo[0] = std::min(lo[0], i);
          hi[0] = std::max(hi[0], i);
          lo[1] = std::min(lo[1], j);
          hi[1] = std::max(hi[1], j);
          lo[2] = std::min(lo[2], k);
          hi[2] = std::max(hi[2], k);
        }
      }
    }
  }
  if (hi[0] < 0)
  {
    itkGenericExceptionMacro(<< "CropCTToUltrasound: the mask selects no voxel");
  }
  // Its 8 corners through the transform, in CT continuous index space, padded.
  const auto ctRegion = ct->GetBufferedRegion();
  double     clo[3] = { 1e300, 1e300, 1e300 }, chi[3] = { -1e300, -1e300, -1e300 };
  for (int c = 0; c < 8; ++c)
  {
    ContinuousIndex<double, 3> ui;
    ui[0] = region.GetIndex()[0] + ((c & 1) ? hi[0] : lo[0]);
    ui[1] = region.GetIndex()[1] + ((c & 2) ? hi[1] : lo[1]);
    ui[2] = region.GetIndex()[2] + ((c & 4) ? hi[2] : lo[2]);
    Point<double, 3> p;
    us->TransformContinuousIndexToPhysicalPoint(ui, p);
    const auto q = transform->TransformPoint(p);
    // Pad in physical space along every CT axis direction (a cube of +-margin around q).
    for (int e = 0; e < 8; ++e)
    {
      Point<double, 3> r = q;
      r[0] += (e & 1) ? marginMM : -marginMM;
      r[1] += (e & 2) ? marginMM : -marginMM;
      r[2] += (e & 4) ? marginMM : -marginMM;
      const auto ci = ct->TransformPhysicalPointToContinuousIndex<double, double>(r);
      for (unsigned d = 0; d < 3; ++d)
      {
        clo[d] = std::min(clo[d], ci[d]);
        chi[d] = std::max(chi[d], ci[d]);
      }
    }
  }
  CTImageType::RegionType crop;
  for (unsigned d = 0; d < 3; ++d)
  {
    const long first = ctRegion.GetIndex()[d];
    const long last = first + static_cast<long>(ctRegion.GetSize()[d]) - 1;
    long       a = std::max(first, static_cast<long>(std::floor(clo[d])) - 1);
    long       b = std::min(last, static_cast<long>(std::ceil(chi[d])) + 1);
    if (b - a < 1)
    {
      // No overlap even with the margin: keep a minimal valid block (the metric reports the lack of overlap).
      a = std::min(std::max(a, first), last - 1);
      b = a + 1;
    }
    crop.SetIndex(d, a);
    crop.SetSize(d, static_cast<SizeValueType>(b - a + 1));
  }
  auto                   out = CTImageType::New();
  CTImageType::PointType origin;
  ct->TransformIndexToPhysicalPoint(crop.GetIndex(), origin);
  CTImageType::RegionType outRegion;
  outRegion.SetSize(crop.GetSize());
  out->SetRegions(outRegion);
  out->SetOrigin(origin);
  out->SetSpacing(ct->GetSpacing());
  out->SetDirection(ct->GetDirection());
  out->Allocate();
  const long    sn0 = ctRegion.GetSize()[0], sn1 = ctRegion.GetSize()[1];
  const float * src = ct->GetBufferPointer();
  float *       dst = out->GetBufferPointer();
  const long    n0 = crop.GetSize()[0], n1 = crop.GetSize()[1], n2 = crop.GetSize()[2];
  const long    o0 = crop.GetIndex()[0] - ctRegion.GetIndex()[0], o1 = crop.GetIndex()[1] - ctRegion.GetIndex()[1],
             o2 = crop.GetIndex()[2] - ctRegion.GetIndex()[2];
  for (long k = 0; k < n2; ++k)
  {
    for (long j = 0; j < n1; ++j)
    {
      std::copy_n(src + o0 + sn0 * ((o1 + j) + sn1 * (o2 + k)), n0, dst + n0 * (j + n1 * k));
    }
  }
  return out;
}

CTImageType::Pointer
ShrinkCTByAveraging(const CTImageType * ct, const std::array<unsigned int, 3> & factors)
{
  if (!ct)
  {
    itkGenericExceptionMacro(<< "ShrinkCTByAveraging: the CT is null");
  }
  const auto region = ct->GetBufferedRegion();
  long       n[3], m[3], f[3];
  for (unsigned d = 0; d < 3; ++d)
  {
    if (factors[d] < 1)
    {
      itkGenericExceptionMacro(<< "ShrinkCTByAveraging: factor " << d << " is 0");
    }
    n[d] = static_cast<long>(region.GetSize()[d]);
    f[d] = static_cast<long>(factors[d]);
    m[d] = (n[d] + f[d] - 1) / f[d];
  }
  if (n[0] * n[1] * n[2] == 0)
  {
    itkGenericExceptionMacro(<< "ShrinkCTByAveraging: the CT is empty");
  }
  auto                       out = CTImageType::New();
  CTImageType::RegionType    outRegion;
  CTImageType::SpacingType   spacing;
  ContinuousIndex<double, 3> firstCentre;
  for (unsigned d = 0; d < 3; ++d)
  {
    outRegion.SetSize(d, static_cast<SizeValueType>(m[d]));
    spacing[d] = ct->GetSpacing()[d] * f[d];
    firstCentre[d] = region.GetIndex()[d] + 0.5 * (f[d] - 1);
  }
  CTImageType::PointType origin;
  ct->TransformContinuousIndexToPhysicalPoint(firstCentre, origin);
  out->SetRegions(outRegion);
  out->SetSpacing(spacing);
  out->SetOrigin(origin);
  out->SetDirection(ct->GetDirection());
  out->Allocate();
  const float * src = ct->GetBufferPointer();
  float *       dst = out->GetBufferPointer();
  // Sums per output voxel (double), then divided by the number of voxels each block holds.
  std::vector<double> sum(static_cast<size_t>(m[0] * m[1] * m[2]), 0.0);
  std::vector<double> rowSum(static_cast<size_t>(m[0]));
  for (long k = 0; k < n[2]; ++k)
  {
    for (long j = 0; j < n[1]; ++j)
    {
      const float * row = src + n[0] * (j + n[1] * k);
      std::fill(rowSum.begin(), rowSum.end(), 0.0);
      for (long i = 0; i < n[0]; ++i)
      {
        rowSum[i / f[0]] += row[i];
      }
      double * o = sum.data() + m[0] * (j / f[1] + m[1] * (k / f[2]));
      for (long i = 0; i < m[0]; ++i)
      {
        o[i] += rowSum[i];
      }
    }
  }
  for (long k = 0; k < m[2]; ++k)
  {
    const long ck = std::min(f[2], n[2] - k * f[2]);
    for (long j = 0; j < m[1]; ++j)
    {
      const long cj = std::min(f[1], n[1] - j * f[1]);
      for (long i = 0; i < m[0]; ++i)
      {
        const long   ci = std::min(f[0], n[0] - i * f[0]);
        const size_t v = static_cast<size_t>(i + m[0] * (j + m[1] * k));
        dst[v] = static_cast<float>(sum[v] / static_cast<double>(ci * cj * ck));
      }
    }
  }
  return out;
}

namespace
{
// The options of levels [first, last) of a registration as a registration of their own, without the
// wrong-level check and with one first-level run (the search-radius and tolerance schedule kept), on the
// registration's field of view (mask, or null).
UltrasoundRigidRegistrationOptions
levelsAsRegistration(const UltrasoundRigidRegistrationOptions & options,
                     const UltrasoundMaskImageType *            mask,
                     size_t                                     first,
                     size_t                                     last,
                     unsigned int                               seed)
{
  // Levels [first, last) of a per-level list whose last value repeats.
  auto part = [first, last](const auto & v) {
    std::decay_t<decltype(v)> out;
    for (size_t level = first; level < last && !v.empty(); ++level)
    {
      out.push_back(ValueForLevel(v, level, v.front()));
    }
    return out;
  };
  UltrasoundRigidRegistrationOptions o = options;
  o.ShrinkFactors = part(options.ShrinkFactors);
  o.IterationsPerLevel = part(options.IterationsPerLevel);
  o.EvaluationsPerLevel = part(options.EvaluationsPerLevel);
  o.PopulationPerLevel = part(options.PopulationPerLevel);
  o.PatchHalfWidthMM = part(options.PatchHalfWidthMM);
  o.MeasurePerLevel = part(options.MeasurePerLevel);
  const double radiusFactor = std::pow(options.LevelRadiusFactor, static_cast<double>(first));
  o.InitialTranslationRadius *= radiusFactor;
  o.InitialRotationRadius *= radiusFactor;
  o.Epsilon *= radiusFactor;
  o.FirstLevelRuns = 1;
  o.CheckNeighbouringLevels = false;
  o.Seed = seed;
  o.Mask = mask;
  return o;
}

// RegisterUltrasoundRigid's wrong-level check (CheckNeighbouringLevels): a first-level search from the
// result moved by one vertebra along the spine, each way; a candidate that beats the registration's own
// first level there, on another level, is refined through the remaining levels and taken if it also
// beats the result on the finest level.
void
checkNeighbouringLevels(const CTImageType *                        ct,
                        const UltrasoundImageType *                us,
                        const Vector<double, 3> &                  beamDirection,
                        const LabelImageType *                     labels,
                        const std::vector<LabelInfo> &             infos,
                        const Point<double, 3> &                   spineCentre,
                        const UltrasoundMaskImageType *            mask,
                        const UltrasoundRigidRegistrationOptions & options,
                        double                                     firstLevelBest,
                        UltrasoundRigidRegistrationResult &        result)
{
  // One vertebra: the mean step between the centroids of adjacent vertebrae (CT space; labels count the
  // vertebrae in spine order, VerSe's convention, so a gap in the labels is a missing vertebra).
  const Vector<double, 3> step =
    (infos.back().Centroid - infos.front().Centroid) / static_cast<double>(infos.back().Label - infos.front().Label);
  const double stepSquared = step.GetSquaredNorm();
  if (!(stepSquared > 0.0))
  {
    return;
  }
  // The labelled spine's centre (CT) as the result sees it (ultrasound world); a pose's level relative to
  // the result is how far it moves that point's CT image along the step, in steps.
  const RigidTransformType::ConstPointer original = result.Transform;
  const auto                             seen = InvertRigid(original)->TransformPoint(spineCentre);
  auto                                   levelOf = [&](const RigidTransformType * t) {
    return static_cast<int>(std::lround((t->TransformPoint(seen) - spineCentre) * step / stepSquared));
  };
  const size_t       levels = options.ShrinkFactors.size();
  std::ostringstream report;
  report << "; level check:";
  for (const int shift : { -1, 1 })
  {
    auto start = RigidTransformType::New();
    start->SetCenter(original->GetCenter());
    start->SetParameters(original->GetParameters());
    start->SetTranslation(original->GetTranslation() + static_cast<double>(shift) * step);
    const unsigned seed = options.Seed + (shift < 0 ? 15485863u : 32452843u);
    auto           checkOptions = levelsAsRegistration(options, mask, 0, 1, seed);
    if (options.NeighbouringLevelEvaluations > 0)
    {
      checkOptions.EvaluationsPerLevel = { options.NeighbouringLevelEvaluations };
    }
    auto candidate = RegisterUltrasoundRigid(ct, us, beamDirection, labels, start, checkOptions);
    result.Evaluations += candidate.Evaluations;
    int  level = levelOf(candidate.Transform);
    bool finest = levels == 1; // with a single level the first level is the finest
    bool taken = false;
    report << " from " << (shift < 0 ? "" : "+") << shift << " vertebra: level " << level << ", first level "
           << candidate.MetricFinal;
    if (!finest && level != 0 && candidate.MetricFinal < firstLevelBest)
    {
      candidate = RegisterUltrasoundRigid(
        ct, us, beamDirection, labels, candidate.Transform, levelsAsRegistration(options, mask, 1, levels, seed + 1u));
      result.Evaluations += candidate.Evaluations;
      level = levelOf(candidate.Transform);
      finest = true;
      report << ", finest " << candidate.MetricFinal << " (level " << level << ")";
    }
    if (finest && level != 0 && candidate.MetricFinal < result.MetricFinal)
    {
      taken = true;
      result.Transform = ToRigidTransform(candidate.Transform, original->GetCenter());
      result.MetricFinal = candidate.MetricFinal;
      result.Converged = candidate.Converged;
      result.LevelShift = level;
    }
    report << (taken ? " (taken)" : "") << (shift < 0 ? ";" : "");
  }
  // The History's last entry stays MetricFinal (non-increasing: a candidate is taken only if lower).
  result.History.emplace_back(result.Evaluations, result.MetricFinal);
  result.StopReason += report.str();
}
/** The fraction of the ultrasound's field of view (the mask, else every
 * voxel; every 3rd voxel along each axis) that `transform` maps into the CT's
 * grid. */
double
fieldOfViewFractionInCT(const CTImageType *             ct,
                        const UltrasoundImageType *     us,
                        const UltrasoundMaskImageType * mask,
                        const Transform<double, 3, 3> * transform)
{
  const auto            region = us->GetLargestPossibleRegion();
  const auto            size = region.GetSize();
  const auto            ctRegion = ct->GetLargestPossibleRegion();
  const unsigned char * m = mask ? mask->GetBufferPointer() : nullptr;
  size_t                seen = 0, inside = 0;
  for (SizeValueType k = 0; k < size[2]; k += 3)
  {
    for (SizeValueType j = 0; j < size[1]; j += 3)
    {
      for (SizeValueType i = 0; i < size[0]; i += 3)
      {
        if (m && !m[(k * size[1] + j) * size[0] + i])
        {
          continue;
        }
        ++seen;
        Index<3> ui;
        ui[0] = region.GetIndex()[0] + static_cast<IndexValueType>(i);
        ui[1] = region.GetIndex()[1] + static_cast<IndexValueType>(j);
        ui[2] = region.GetIndex()[2] + static_cast<IndexValueType>(k);
        Point<double, 3> p;
        us->TransformIndexToPhysicalPoint(ui, p);
        const auto ci = ct->TransformPhysicalPointToContinuousIndex<double, double>(transform->TransformPoint(p));
        bool       in = true;
        for (unsigned d = 0; d < 3; ++d)
        {
          in = in && ci[d] >= ctRegion.GetIndex()[d] - 0.5 &&
               ci[d] <= ctRegion.GetIndex()[d] + static_cast<double>(ctRegion.GetSize()[d]) - 0.5;
        }
        inside += in;
      }
    }
  }
  return seen ? static_cast<double>(inside) / static_cast<double>(seen) : 0.0;
}
} // namespace

UltrasoundRigidRegistrationResult
RegisterUltrasoundRigid(const CTImageType *                        ct,
                        const UltrasoundImageType *                us,
                        const Vector<double, 3> &                  beamDirection,
                        const LabelImageType *                     labels,
                        const RigidTransformType *                 init,
                        const UltrasoundRigidRegistrationOptions & options)
{
  const auto t0 = std::chrono::steady_clock::now();
  if (!ct || !us)
  {
    itkGenericExceptionMacro(<< "RegisterUltrasoundRigid: the CT and the ultrasound volume are required");
  }
  if (options.ShrinkFactors.empty())
  {
    itkGenericExceptionMacro(<< "RegisterUltrasoundRigid: no resolution level");
  }
  const UltrasoundProbeGeometry probe =
    options.UseProbeGeometry ? options.Probe : UltrasoundProbeGeometry::MakeLinear(beamDirection);
  probe.Validate();

  // Rotation centre (ultrasound world): the labelled spine's centroid seen through the initial pose.
  RigidTransformType::InputPointType center;
  std::vector<LabelInfo>             infos;
  Point<double, 3>                   spineCentre; // CT (with labels): the voxel-weighted centroid of the spine
  if (labels)
  {
    CheckLabelMapMatches(ct, labels);
    infos = ComputeLabelInfo(labels);
    if (infos.empty())
    {
      itkGenericExceptionMacro(<< "RegisterUltrasoundRigid: the label map has no labelled voxel");
    }
    double            w = 0.0;
    Vector<double, 3> acc;
    acc.Fill(0.0);
    for (const auto & i : infos)
    {
      acc += i.Centroid.GetVectorFromOrigin() * static_cast<double>(i.NumberOfVoxels);
      w += static_cast<double>(i.NumberOfVoxels);
    }
    for (unsigned d = 0; d < 3; ++d)
    {
      spineCentre[d] = acc[d] / w;
    }
    center = init ? InvertRigid(init)->TransformPoint(spineCentre) : spineCentre;
  }
  else
  {
    ContinuousIndex<double, 3> ci;
    const auto                 r = us->GetLargestPossibleRegion();
    for (unsigned d = 0; d < 3; ++d)
    {
      ci[d] = r.GetIndex()[d] + 0.5 * (r.GetSize()[d] - 1.0);
    }
    us->TransformContinuousIndexToPhysicalPoint(ci, center);
  }
  UltrasoundMaskImageType::ConstPointer mask = options.Mask;
  if (!mask && options.FieldOfViewFromNonZero)
  {
    mask = MakeUltrasoundFieldOfViewMask(us).GetPointer();
  }
  // The optimiser's rotation centre: the centroid of the field of view, so that
  // rotations barely move what the ultrasound sees (rotations about the spine's
  // centroid, some 40 mm anterior of the posterior elements, would couple each
  // rotation with a large translation there). The result keeps `center`.
  RigidTransformType::InputPointType optimizationCenter = center;
  if (options.RotateAboutFieldOfView)
  {
    optimizationCenter = ComputeFieldOfViewCentroid(us, mask);
  }
  RigidTransformType::Pointer transform;
  if (init)
  {
    transform = ToRigidTransform(init, optimizationCenter);
  }
  else
  {
    transform = RigidTransformType::New();
    transform->SetCenter(optimizationCenter);
  }
  const RigidTransformType::ParametersType initialParameters = transform->GetParameters();
  // A start that puts the ultrasound beside the CT has nothing to register
  // (typically an identity start where the world and CT frames differ).
  const double overlap = fieldOfViewFractionInCT(ct, us, mask, transform);
  if (overlap < 0.2)
  {
    itkGenericExceptionMacro(<< "the ultrasound and the CT barely overlap at the start pose: "
                             << static_cast<int>(std::round(100.0 * overlap))
                             << " % of the ultrasound's field of view maps into the CT (at least 20 % is needed); "
                                "give an initial world-to-CT transform (register-us --init) that puts the ultrasound "
                                "over the CT");
  }
  // Only the part of the CT the search can reach is sampled: a crop keeps the
  // resampling's memory traffic small (a full-size CT is 150 MB).
  CTImageType::ConstPointer movingCT = ct;
  if (options.CropMarginMM > 0.0)
  {
    movingCT = CropCTToUltrasound(ct, us, mask, transform, options.CropMarginMM).GetPointer();
  }
  if (options.CouplingGel)
  {
    movingCT = ReplaceOutsideAirWithCouplingGel(movingCT, options.AirThresholdHU, options.CouplingGelHU).GetPointer();
  }

  UltrasoundRigidRegistrationResult result;
  auto                              generator = Statistics::NormalVariateGenerator::New();
  generator->Initialize(static_cast<int>(options.Seed));
  bool        allConverged = true;
  std::string lastStop;
  double      firstLevelBest = 0.0; // the first level's best -LC2 (CheckNeighbouringLevels)
  // Progress: the fraction of the levels' evaluation budgets (the first level's runs included).
  const size_t levels = options.ShrinkFactors.size();
  double       budget = 0.0;
  for (size_t level = 0; level < levels; ++level)
  {
    budget +=
      ValueForLevel(options.EvaluationsPerLevel, level, 400) * (level == 0 ? std::max(1u, options.FirstLevelRuns) : 1u);
  }
  auto report = [&](size_t level, SizeValueType evaluations, double best) {
    ReportProgress(options.Progress,
                   t0,
                   "level " + std::to_string(level + 1) + "/" + std::to_string(levels),
                   evaluations,
                   best,
                   static_cast<double>(evaluations) / std::max(1.0, budget));
  };
  for (size_t level = 0; level < options.ShrinkFactors.size(); ++level)
  {
    const bool finest = level + 1 == options.ShrinkFactors.size();
    auto       metric = LC2Metric::New();
    metric->SetFixedImage(us);
    // Coarse levels sample a CT smoothed to their resolution (anti-aliasing: a
    // point-sampled CT on a grid of several mm misses or aliases thin bone,
    // while the ultrasound there is block-averaged).
    CTImageType::ConstPointer levelCT = movingCT;
    const double              usSpacing = std::min({ us->GetSpacing()[0], us->GetSpacing()[1], us->GetSpacing()[2] });
    const double              sigma = options.CoarseSmoothingFactor * (options.ShrinkFactors[level] - 1.0) * usSpacing;
    SmoothingRecursiveGaussianImageFilter<CTImageType, CTImageType>::SigmaArrayType sigmas;
    sigmas.Fill(sigma);
    if (sigma > 0.0)
    {
      using SmoothType = SmoothingRecursiveGaussianImageFilter<CTImageType, CTImageType>;
      auto smooth = SmoothType::New();
      smooth->SetInput(levelCT);
      smooth->SetSigmaArray(sigmas);
      if (options.MaximumNumberOfThreads > 0)
      {
        smooth->SetNumberOfWorkUnits(options.MaximumNumberOfThreads);
      }
      smooth->Update();
      levelCT = smooth->GetOutput();
    }
    if (options.ShrinkCTForCoarseLevels && options.ShrinkFactors[level] > 1)
    {
      // The smoothed CT averaged over blocks of about half the level's grid
      // spacing: a smaller image to sample (the crop no longer fits in cache).
      std::array<unsigned int, 3> factors;
      bool                        shrink = false;
      for (unsigned d = 0; d < 3; ++d)
      {
        const double h = movingCT->GetSpacing()[d];
        factors[d] =
          static_cast<unsigned>(std::max(1L, std::lround(0.5 * options.ShrinkFactors[level] * usSpacing / h)));
        shrink = shrink || factors[d] > 1;
      }
      if (shrink)
      {
        levelCT = ShrinkCTByAveraging(levelCT, factors).GetPointer();
      }
    }
    metric->SetMovingImage(levelCT);
    metric->SetMovingTransform(transform);
    metric->SetProbeGeometry(probe);
    metric->SetSimulationParameters(options.Simulation);
    metric->SetEvaluationShrinkFactor(options.ShrinkFactors[level]);
    if (mask)
    {
      metric->SetFixedImageMask(mask);
    }
    using Measure = UltrasoundRigidRegistrationOptions::MeasureType;
    SetUltrasoundMeasure(metric.GetPointer(),
                         ValueForLevel(options.MeasurePerLevel, level, Measure::Simulation),
                         ValueForLevel(options.PatchHalfWidthMM, level, 5.0),
                         options.ShrinkFactors[level] * usSpacing);
    metric->SetMaximumNumberOfThreads(options.MaximumNumberOfThreads);
    metric->SetMinimumOverlapFraction(options.MinimumOverlapFraction);
    metric->SetFitBoneInterfaceValue(options.FitBoneInterfaceValue);
    metric->Initialize();
    // The level's start pose on its own grid: the first History entry of the level.
    const RigidTransformType::ParametersType levelStartParameters = transform->GetParameters();
    const double                             levelStartValue = metric->GetValue();
    result.Evaluations += 1;
    if (level == 0)
    {
      result.MetricInitial = levelStartValue;
    }
    const SizeValueType levelStartEvaluations = result.Evaluations;
    result.HistoryLevelStarts.push_back(result.History.size());
    result.History.emplace_back(levelStartEvaluations, levelStartValue);
    double levelBest = levelStartValue;

    const double radiusFactor = std::pow(options.LevelRadiusFactor, static_cast<double>(level));
    const double tr = options.InitialTranslationRadius * radiusFactor;
    const double rr = options.InitialRotationRadius * radiusFactor;
    std::string  stop;
    bool         converged = false;
    if (options.Optimizer == UltrasoundRigidRegistrationOptions::OptimizerType::CMAES)
    {
      // The first level runs FirstLevelRuns independent searches from the
      // start (different seeds) and keeps the best; later levels one.
      const unsigned runs = level == 0 ? std::max(1u, options.FirstLevelRuns) : 1u;
      // One single-threaded metric clone per thread evaluates the population
      // members; one pool for the level's runs.
      const unsigned                         threads = options.MaximumNumberOfThreads > 0
                                                         ? options.MaximumNumberOfThreads
                                                         : MultiThreaderBase::GetGlobalDefaultNumberOfThreads();
      ThreadPoolPopulationEvaluator::Pointer pool;
      if (threads > 1)
      {
        pool = ThreadPoolPopulationEvaluator::New();
        pool->SetNumberOfWorkUnits(threads);
        LC2Metric * parent = metric;
        pool->SetMetricFactory([parent]() {
          LC2Metric::Pointer c = parent->Clone();
          c->SetMaximumNumberOfThreads(1);
          return ObjectToObjectMetricBase::Pointer(c.GetPointer());
        });
      }
      auto configure = [&](CMAEvolutionStrategyOptimizerv4 * optimizer, unsigned run) {
        // Scaled coordinates y = s x: rotations in rad, translations in units of tr/rr mm.
        CMAEvolutionStrategyOptimizerv4::ScalesType scales(6);
        for (unsigned i = 0; i < 3; ++i)
        {
          scales[i] = 1.0;
          scales[i + 3] = rr / tr;
        }
        optimizer->SetScales(scales);
        optimizer->SetInitialSigma(rr);
        // The search stays within SearchRange of the initial pose (rotations in
        // rad, translations in mm; Euler3DTransform parameters are rx, ry, rz, tx, ty, tz).
        if (options.SearchRangeMM > 0.0 && options.SearchRangeRadians > 0.0)
        {
          CMAEvolutionStrategyOptimizerv4::ParametersType lower(6), upper(6);
          for (unsigned i = 0; i < 3; ++i)
          {
            lower[i] = initialParameters[i] - options.SearchRangeRadians;
            upper[i] = initialParameters[i] + options.SearchRangeRadians;
            lower[i + 3] = initialParameters[i + 3] - options.SearchRangeMM;
            upper[i + 3] = initialParameters[i + 3] + options.SearchRangeMM;
          }
          optimizer->SetLowerBounds(lower);
          optimizer->SetUpperBounds(upper);
        }
        optimizer->SetSeed(options.Seed + 1000u * static_cast<unsigned>(level) + 7919u * run);
        optimizer->SetPopulationSize(ValueForLevel(options.PopulationPerLevel, level, 0));
        optimizer->SetNumberOfRestarts(options.NumberOfRestarts);
        optimizer->SetMaximumNumberOfEvaluations(ValueForLevel(options.EvaluationsPerLevel, level, 400));
        optimizer->SetParametersTolerance(options.Epsilon * radiusFactor * rr / tr);
        optimizer->SetFunctionTolerance(1e-6);
      };
      // History: one entry per generation (the best value so far), repeated entries dropped.
      auto record = [&](SizeValueType evaluations, double best, bool) {
        levelBest = best;
        if (result.History.back().first != levelStartEvaluations + evaluations || result.History.back().second != best)
        {
          result.History.emplace_back(levelStartEvaluations + evaluations, best);
        }
        report(level, levelStartEvaluations + evaluations, best);
      };
      const auto searches =
        RunIndependentCMAES(metric, levelStartParameters, levelStartValue, runs, pool, configure, record);
      for (unsigned run = 0; run < runs; ++run)
      {
        stop += (runs > 1 ? (run == 0 ? "run 0: " : "; run " + std::to_string(run) + ": ") : "") +
                searches.StopConditions[run];
      }
      converged = searches.Converged;
      result.Evaluations += searches.Evaluations;
    }
    else
    {
      auto optimizer = OnePlusOneEvolutionaryOptimizerv4<double>::New();
      optimizer->SetNormalVariateGenerator(generator);
      // (1+1)-ES radius in mm; rotations scaled so that one radius is rr radians.
      optimizer->Initialize(tr, 1.1, std::pow(1.1, -0.25));
      OnePlusOneEvolutionaryOptimizerv4<double>::ScalesType scales(6);
      for (unsigned i = 0; i < 3; ++i)
      {
        scales[i] = tr / rr;
        scales[i + 3] = 1.0;
      }
      optimizer->SetScales(scales);
      optimizer->SetEpsilon(options.Epsilon * radiusFactor);
      optimizer->SetMaximumIteration(ValueForLevel(options.IterationsPerLevel, level, 200));
      optimizer->SetMetric(metric);
      optimizer->SetCatchGetValueException(false);
      // History: one entry per iteration (the (1+1)-ES parent is its best point so far).
      const SizeValueType                         metricEvaluationsBefore = metric->GetNumberOfEvaluations();
      OnePlusOneEvolutionaryOptimizerv4<double> * es = optimizer;
      LC2Metric *                                 levelMetric = metric;
      auto                                        record = [&]() {
        levelBest = std::min(levelBest, es->GetCurrentCost());
        const SizeValueType evaluations =
          levelStartEvaluations + levelMetric->GetNumberOfEvaluations() - metricEvaluationsBefore;
        if (result.History.back().first != evaluations || result.History.back().second != levelBest)
        {
          result.History.emplace_back(evaluations, levelBest);
        }
        report(level, evaluations, levelBest);
      };
      optimizer->AddObserver(IterationEvent(), [&record](const EventObject &) { record(); });
      optimizer->StartOptimization();
      record();
      stop = optimizer->GetStopConditionDescription();
      converged = stop.find("Epsilon") != std::string::npos;
      result.Evaluations += metric->GetNumberOfEvaluations() - metricEvaluationsBefore;
      transform->SetParameters(optimizer->GetCurrentCost() <= levelStartValue ? optimizer->GetCurrentPosition()
                                                                              : levelStartParameters);
    }
    allConverged = allConverged && converged;
    if (level == 0)
    {
      firstLevelBest = levelBest;
    }
    std::ostringstream os;
    os << "level " << level << " (shrink " << options.ShrinkFactors[level] << "): " << stop;
    lastStop += (lastStop.empty() ? "" : "; ") + os.str();
    if (finest)
    {
      result.MetricFinal = levelBest;
      if (options.ShrinkFactors.size() > 1)
      {
        // Report the initial value on the same (finest) grid as the final one.
        const auto best = transform->GetParameters();
        transform->SetParameters(initialParameters);
        result.MetricInitial = metric->GetValue();
        transform->SetParameters(best);
      }
    }
  }
  result.Transform = ToRigidTransform(transform, center);
  result.Converged = allConverged;
  result.StopReason = lastStop;
  if (options.CheckNeighbouringLevels && infos.size() >= 2)
  {
    checkNeighbouringLevels(ct, us, beamDirection, labels, infos, spineCentre, mask, options, firstLevelBest, result);
  }
  result.Seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return result;
}

} // namespace spinereg
} // namespace itk
