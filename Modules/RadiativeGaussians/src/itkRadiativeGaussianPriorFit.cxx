/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkRadiativeGaussianPriorFit.h"
#include "itkRadiativeGaussianImageLosses.h"
#include "itkRadiativeGaussianSource.h"
#include "itkSpineRegIO.h"
#include "itkSpineRegLabelUtilities.h"

#include <algorithm>
#include <chrono>
#include <cmath>

namespace itk
{
namespace spinereg
{
DensityImageType::Pointer
ComputeVertebraAttenuation(const CTImageType *    ct,
                           const LabelImageType * labels,
                           int                    label,
                           double                 muWater,
                           double                 marginMM,
                           double                 backgroundHU)
{
  CheckImageIsUsable(ct, "CT");
  if (!labels)
  {
    itkGenericExceptionMacro(<< "ComputeVertebraAttenuation: null label map");
  }
  CheckLabelMapMatches(ct, labels);
  const LabelInfo info = GetLabelInfo(labels, label); // throws on an empty label
  const auto      region = ct->GetBufferedRegion();
  Index<3>        lo, hi;
  for (int d = 0; d < 3; ++d)
  {
    const auto m = static_cast<IndexValueType>(std::ceil(marginMM / ct->GetSpacing()[d]));
    lo[d] = std::max(region.GetIndex()[d], info.LowerIndex[d] - m);
    hi[d] =
      std::min(region.GetIndex()[d] + static_cast<IndexValueType>(region.GetSize()[d]) - 1, info.UpperIndex[d] + m);
  }
  auto                         out = DensityImageType::New();
  DensityImageType::RegionType r;
  DensityImageType::SizeType   size;
  for (int d = 0; d < 3; ++d)
  {
    size[d] = static_cast<SizeValueType>(hi[d] - lo[d] + 1);
  }
  r.SetSize(size);
  out->SetRegions(r);
  DensityImageType::PointType origin;
  ct->TransformIndexToPhysicalPoint(lo, origin);
  out->SetOrigin(origin);
  out->SetSpacing(ct->GetSpacing());
  out->SetDirection(ct->GetDirection());
  out->Allocate();
  float * o = out->GetBufferPointer();
  size_t  k = 0;
  for (IndexValueType z = lo[2]; z <= hi[2]; ++z)
  {
    for (IndexValueType y = lo[1]; y <= hi[1]; ++y)
    {
      for (IndexValueType x = lo[0]; x <= hi[0]; ++x, ++k)
      {
        const Index<3> idx = { { x, y, z } };
        o[k] = labels->GetPixel(idx) == label
                 ? static_cast<float>(std::max(0.0, muWater * (ct->GetPixel(idx) - backgroundHU) / 1000.0))
                 : 0.0f;
      }
    }
  }
  return out;
}

DensityImageType::Pointer
ShrinkByAveraging(const DensityImageType * image, unsigned int factor)
{
  if (!image || factor == 0)
  {
    itkGenericExceptionMacro(<< "ShrinkByAveraging: null image or zero factor");
  }
  const auto                 in = image->GetBufferedRegion().GetSize();
  DensityImageType::SizeType size;
  for (int d = 0; d < 3; ++d)
  {
    size[d] = std::max<SizeValueType>(1, in[d] / factor);
  }
  auto out = DensityImageType::New();
  out->SetRegions(size);
  auto                       spacing = image->GetSpacing();
  ContinuousIndex<double, 3> c;
  for (int d = 0; d < 3; ++d)
  {
    const unsigned f = in[d] >= factor ? factor : 1;
    spacing[d] *= f;
    c[d] = image->GetBufferedRegion().GetIndex()[d] + (f - 1) / 2.0;
  }
  DensityImageType::PointType origin;
  image->TransformContinuousIndexToPhysicalPoint(c, origin);
  out->SetOrigin(origin);
  out->SetSpacing(spacing);
  out->SetDirection(image->GetDirection());
  out->Allocate();
  out->FillBuffer(0.0f);
  const float * p = image->GetBufferPointer();
  float *       q = out->GetBufferPointer();
  unsigned      f[3];
  for (int d = 0; d < 3; ++d)
  {
    f[d] = in[d] >= factor ? factor : 1;
  }
  const double w = 1.0 / (f[0] * f[1] * f[2]);
  for (SizeValueType z = 0; z < size[2] * f[2]; ++z)
  {
    for (SizeValueType y = 0; y < size[1] * f[1]; ++y)
    {
      for (SizeValueType x = 0; x < size[0] * f[0]; ++x)
      {
        q[(z / f[2]) * size[0] * size[1] + (y / f[1]) * size[0] + x / f[0]] +=
          static_cast<float>(w * p[z * in[0] * in[1] + y * in[0] + x]);
      }
    }
  }
  return out;
}

namespace
{
void
CheckSameGrid(const DensityImageType * a, const DensityImageType * b)
{
  if (!a || !b || a->GetBufferedRegion().GetSize() != b->GetBufferedRegion().GetSize())
  {
    itkGenericExceptionMacro(<< "image comparison: the images are null or of different sizes");
  }
}
double
Range(const DensityImageType * ref)
{
  const auto   n = ref->GetBufferedRegion().GetNumberOfPixels();
  const auto * p = ref->GetBufferPointer();
  const auto   mm = std::minmax_element(p, p + n);
  return std::max(1e-12, static_cast<double>(*mm.second) - *mm.first);
}
} // namespace

double
ComputeImagePSNR(const DensityImageType * image, const DensityImageType * reference)
{
  CheckSameGrid(image, reference);
  return radgs::PSNR(image->GetBufferPointer(),
                     reference->GetBufferPointer(),
                     reference->GetBufferedRegion().GetNumberOfPixels(),
                     Range(reference));
}

double
ComputeImageSSIM(const DensityImageType * image, const DensityImageType * reference)
{
  CheckSameGrid(image, reference);
  const auto        s = reference->GetBufferedRegion().GetSize();
  const radgs::Dims d = { { static_cast<int>(s[0]), static_cast<int>(s[1]), static_cast<int>(s[2]) } };
  return radgs::SSIM(image->GetBufferPointer(), reference->GetBufferPointer(), d, 3, Range(reference), nullptr);
}

RadiativeGaussianAdam::RadiativeGaussianAdam(size_t n,
                                             double lrDensity,
                                             double lrCenter,
                                             double lrQuaternion,
                                             double lrLogScale)
  : m_M(n, 0.0)
  , m_V(n, 0.0)
  , m_Rates{ lrDensity, lrCenter, lrQuaternion, lrLogScale }
{}

void
RadiativeGaussianAdam::Step(std::vector<double> & x, const std::vector<double> & g, double lrScale)
{
  if (x.size() != m_M.size() || g.size() != m_M.size())
  {
    itkGenericExceptionMacro(<< "RadiativeGaussianAdam: parameter and gradient sizes differ from the optimiser's");
  }
  constexpr double b1 = 0.9, b2 = 0.999, eps = 1e-12;
  ++m_T;
  const double c1 = 1.0 - std::pow(b1, m_T), c2 = 1.0 - std::pow(b2, m_T);
  const double minLog = std::log(RadiativeGaussianSet::GetMinimumScale()) + 0.5;
  const double maxLog = std::log(RadiativeGaussianSet::GetMaximumScale()) - 0.5;
  for (size_t k = 0; k < x.size(); ++k)
  {
    const unsigned j = k % RadiativeGaussianSet::ParametersPerGaussian;
    const int      kind = j == 0 ? 0 : (j < 4 ? 1 : (j < 8 ? 2 : 3));
    m_M[k] = b1 * m_M[k] + (1 - b1) * g[k];
    m_V[k] = b2 * m_V[k] + (1 - b2) * g[k] * g[k];
    x[k] -= lrScale * m_Rates[kind] * (m_M[k] / c1) / (std::sqrt(m_V[k] / c2) + eps);
    if (kind == 0)
    {
      x[k] = std::max(0.0, x[k]);
    }
    else if (kind == 3)
    {
      x[k] = std::min(maxLog, std::max(minLog, x[k]));
    }
  }
  // Keep the quaternions near unit length (the rotation is scale-invariant).
  for (size_t i = 0; i + RadiativeGaussianSet::ParametersPerGaussian <= x.size();
       i += RadiativeGaussianSet::ParametersPerGaussian)
  {
    double * q = x.data() + i + 4;
    double   n = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
    if (!(n > 1e-6))
    {
      q[0] = 1.0;
      q[1] = q[2] = q[3] = 0.0;
      continue;
    }
    for (int c = 0; c < 4; ++c)
    {
      q[c] /= n;
    }
  }
}

RadiativeGaussianPriorResult
FitRadiativeGaussianPriorToDensity(const DensityImageType * target, const RadiativeGaussianPriorOptions & options)
{
  const auto start = std::chrono::steady_clock::now();
  CheckImageIsUsable(target, "vertebra attenuation");
  if (!(options.LatticeSpacing > 0.0) || options.ShrinkFactor == 0)
  {
    itkGenericExceptionMacro(<< "FitRadiativeGaussianPrior: the lattice spacing and shrink factor must be positive");
  }
  DensityImageType::Pointer fitGrid =
    options.ShrinkFactor > 1 ? ShrinkByAveraging(target, options.ShrinkFactor) : DensityImageType::Pointer();
  const DensityImageType * grid = fitGrid ? fitGrid.GetPointer() : target;

  // Lattice initialisation over the voxels with attenuation (inside the label).
  RadiativeGaussianSet set;
  const double         h = options.LatticeSpacing;
  const double         sigma = 0.6 * h;
  const double         overlap = std::pow(std::sqrt(2.0 * M_PI) * sigma / h, 3);
  const auto           size = target->GetBufferedRegion().GetSize();
  const auto           sp = target->GetSpacing();
  int                  step[3];
  for (int d = 0; d < 3; ++d)
  {
    step[d] = std::max(1, static_cast<int>(std::lround(h / sp[d])));
  }
  for (SizeValueType z = step[2] / 2; z < size[2]; z += step[2])
  {
    for (SizeValueType y = step[1] / 2; y < size[1]; y += step[1])
    {
      for (SizeValueType x = step[0] / 2; x < size[0]; x += step[0])
      {
        Index<3> idx = {
          { static_cast<IndexValueType>(x), static_cast<IndexValueType>(y), static_cast<IndexValueType>(z) }
        };
        for (int d = 0; d < 3; ++d)
        {
          idx[d] += target->GetBufferedRegion().GetIndex()[d];
        }
        const float v = target->GetPixel(idx);
        if (v <= 0.0f)
        {
          continue;
        }
        DensityImageType::PointType p;
        target->TransformIndexToPhysicalPoint(idx, p);
        RadiativeGaussianSet::Gaussian g;
        g.Density = v / overlap;
        g.Center = { { p[0], p[1], p[2] } };
        g.LogScale = { { std::log(sigma), std::log(sigma), std::log(sigma) } };
        set.AddGaussian(g);
      }
    }
  }
  if (set.Empty())
  {
    itkGenericExceptionMacro(<< "FitRadiativeGaussianPrior: the vertebra has no voxel with positive attenuation"
                             << " (empty label?)");
  }

  auto source = RadiativeGaussianSource::New();
  source->SetReferenceImage(grid);
  source->SetCutoffSigma(options.CutoffSigma);
  const size_t n = grid->GetBufferedRegion().GetNumberOfPixels();
  auto         upstream = DensityImageType::New();
  upstream->CopyInformation(grid);
  upstream->SetRegions(grid->GetBufferedRegion().GetSize());
  upstream->Allocate();
  upstream->CopyInformation(grid);
  RadiativeGaussianAdam        adam(set.GetParameters().size(),
                             options.LearningRateDensity,
                             options.LearningRateCenter,
                             options.LearningRateQuaternion,
                             options.LearningRateLogScale);
  RadiativeGaussianPriorResult result;
  std::vector<double>          grad;
  for (unsigned it = 0; it <= options.Iterations; ++it)
  {
    source->SetGaussians(set);
    source->Update();
    const float * v = source->GetOutput()->GetBufferPointer();
    const float * t = grid->GetBufferPointer();
    float *       u = upstream->GetBufferPointer();
    double        loss = 0.0;
    for (size_t k = 0; k < n; ++k)
    {
      const double d = static_cast<double>(v[k]) - t[k];
      loss += 0.5 * d * d / n;
      u[k] = static_cast<float>(d / n);
    }
    if (it == 0)
    {
      result.InitialLoss = loss;
    }
    result.FinalLoss = loss;
    if (it == options.Iterations)
    {
      break;
    }
    source->ComputeGradient(upstream, grad);
    // Cosine decay of the step to a tenth.
    const double lrScale = 0.1 + 0.9 * 0.5 * (1.0 + std::cos(M_PI * it / std::max(1u, options.Iterations)));
    adam.Step(set.GetParameters(), grad, lrScale);
    result.Iterations = it + 1;
  }
  set.Validate();
  result.Gaussians = set;
  result.Target = const_cast<DensityImageType *>(target);
  auto full = RadiativeGaussianSource::New();
  full->SetReferenceImage(target);
  full->SetCutoffSigma(options.CutoffSigma);
  full->SetGaussians(set);
  full->Update();
  result.Fitted = full->GetOutput();
  result.Fitted->DisconnectPipeline();
  result.PSNR = ComputeImagePSNR(result.Fitted, target);
  result.SSIM = ComputeImageSSIM(result.Fitted, target);
  result.Seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return result;
}

RadiativeGaussianPriorResult
FitRadiativeGaussianPrior(const CTImageType *                   ct,
                          const LabelImageType *                labels,
                          int                                   label,
                          const RadiativeGaussianPriorOptions & options)
{
  auto target = ComputeVertebraAttenuation(ct, labels, label, options.MuWater, options.MarginMM, options.BackgroundHU);
  return FitRadiativeGaussianPriorToDensity(target, options);
}

} // namespace spinereg
} // namespace itk
