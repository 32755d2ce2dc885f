/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkLC2Metric.h"

#include "itkSpineRegIO.h"
#include "itkSpineRegLabelUtilities.h"

#include <algorithm>
#include <cmath>

namespace itk
{
namespace
{
constexpr unsigned NumberOfChannels = 16;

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
      const long          ia = static_cast<long>(line) % n[a], ib = static_cast<long>(line) / n[a];
      float *             p = data + ia * st[a] + ib * st[b];
      std::vector<double> prefix(len + 1, 0.0);
      for (long i = 0; i < len; ++i)
      {
        prefix[i + 1] = prefix[i] + p[i * st[axis]];
      }
      for (long i = 0; i < len; ++i)
      {
        const long lo = std::max(0L, i - r), hi = std::min(len, i + r + 1);
        p[i * st[axis]] = static_cast<float>(prefix[hi] - prefix[lo]);
      }
    },
    nullptr);
}
} // namespace

LC2Metric::LC2Metric()
{
  m_EvalOrigin.Fill(0.0);
  m_EvalSpacing.Fill(1.0);
}

void
LC2Metric::CopySettingsTo(Self * o) const
{
  o->m_FixedImage = m_FixedImage;
  o->m_MovingImage = m_MovingImage;
  o->m_FixedImageMask = m_FixedImageMask;
  if (m_MovingTransform)
  {
    o->m_MovingTransform = m_MovingTransform->Clone();
  }
  o->m_ProbeGeometry = m_ProbeGeometry;
  o->m_SimulationParameters = m_SimulationParameters;
  o->m_EvaluationShrinkFactor = m_EvaluationShrinkFactor;
  o->m_UsePatchLC2 = m_UsePatchLC2;
  o->m_PatchRadius = m_PatchRadius;
  o->m_PatchStride = m_PatchStride;
  o->m_MinimumOverlapFraction = m_MinimumOverlapFraction;
  o->m_FitBoneInterfaceValue = m_FitBoneInterfaceValue;
  o->m_NoOverlapValue = m_NoOverlapValue;
  o->m_FiniteDifferenceStep = m_FiniteDifferenceStep;
  o->m_ParameterSteps = m_ParameterSteps;
  o->m_MaximumNumberOfThreads = m_MaximumNumberOfThreads;
}

LightObject::Pointer
LC2Metric::InternalClone() const
{
  Pointer clone = Self::New();
  CopySettingsTo(clone);
  if (m_Initialized)
  {
    // Copy the prepared state instead of re-validating the inputs.
    clone->m_EvalSize = m_EvalSize;
    clone->m_EvalOrigin = m_EvalOrigin;
    clone->m_EvalSpacing = m_EvalSpacing;
    clone->m_EvalU = m_EvalU;
    clone->m_EvalMask = m_EvalMask;
    clone->m_UMax = m_UMax;
    clone->m_UMean = m_UMean;
    auto & k = clone->m_Kernel;
    k.SetCT(m_MovingImage);
    k.SetGrid(m_EvalSize, m_EvalOrigin, m_EvalSpacing, m_FixedImage->GetDirection());
    k.SetProbe(m_ProbeGeometry);
    auto p = m_SimulationParameters;
    p.BoneGradientThreshold /= m_EvaluationShrinkFactor;
    k.SetParameters(p);
    k.SetMask(&clone->m_EvalMask);
    auto threader = MultiThreaderBase::New();
    if (m_MaximumNumberOfThreads > 0)
    {
      threader->SetMaximumNumberOfThreads(m_MaximumNumberOfThreads);
      threader->SetNumberOfWorkUnits(m_MaximumNumberOfThreads);
    }
    k.SetMultiThreader(threader);
    k.Prepare();
    clone->m_Initialized = true;
  }
  return clone.GetPointer();
}

namespace
{
MultiThreaderBase::Pointer
MakeThreader(unsigned int n)
{
  auto threader = MultiThreaderBase::New();
  if (n > 0)
  {
    threader->SetMaximumNumberOfThreads(n);
    threader->SetNumberOfWorkUnits(n);
  }
  return threader;
}
} // namespace

void
LC2Metric::SetMaximumNumberOfThreads(unsigned int n)
{
  if (n != m_MaximumNumberOfThreads)
  {
    m_MaximumNumberOfThreads = n;
    m_Kernel.SetMultiThreader(MakeThreader(n));
    this->Modified();
  }
}

void
LC2Metric::Initialize()
{
  m_Initialized = false;
  if (!m_FixedImage)
  {
    itkExceptionMacro(<< "LC2: no ultrasound (fixed) image set");
  }
  if (!m_MovingImage)
  {
    itkExceptionMacro(<< "LC2: no CT (moving) image set");
  }
  if (!m_MovingTransform)
  {
    itkExceptionMacro(<< "LC2: no moving transform set");
  }
  spinereg::CheckImageIsUsable(m_FixedImage.GetPointer(), "ultrasound volume");
  spinereg::CheckImageIsUsable(m_MovingImage.GetPointer(), "CT");
  m_ProbeGeometry.Validate();
  const auto usRegion = m_FixedImage->GetBufferedRegion();
  if (usRegion != m_FixedImage->GetLargestPossibleRegion())
  {
    itkExceptionMacro(<< "LC2: the ultrasound volume must be fully buffered");
  }
  if (m_FixedImageMask)
  {
    spinereg::CheckLabelMapMatches(m_FixedImage.GetPointer(), m_FixedImageMask.GetPointer());
  }

  // Evaluation grid: blocks of s^3 ultrasound voxels.
  const unsigned s = m_EvaluationShrinkFactor;
  {
    auto grid = spinereg::MakeLC2EvaluationGrid(m_FixedImage, m_FixedImageMask, s, "LC2");
    m_EvalSize = grid.Size;
    m_EvalOrigin = grid.Origin;
    m_EvalSpacing = grid.Spacing;
    m_EvalU = std::move(grid.U);
    m_EvalMask = std::move(grid.Mask);
    m_UMax = grid.UMax;
    m_UMean = grid.UMean;
  }

  // The CT must contain at least one bone interface (|grad HU| >= tau, HU/mm).
  {
    const MovingImageType * ct = m_MovingImage;
    const auto              cs = ct->GetBufferedRegion().GetSize();
    const long              c0 = cs[0], c1 = cs[1], c2 = cs[2];
    const float *           h = ct->GetBufferPointer();
    // The threshold the kernel applies on the evaluation grid (tau / s): a CT
    // smoothed for a coarse level still has its edges, only less steep.
    const double tau = m_SimulationParameters.BoneGradientThreshold / s;
    bool         found = false;
    const auto   sp = ct->GetSpacing();
    for (long k = 1; k + 1 < c2 && !found; ++k)
    {
      for (long j = 1; j + 1 < c1 && !found; ++j)
      {
        const float * row = h + c0 * (j + c1 * k);
        for (long i = 1; i + 1 < c0; ++i)
        {
          const double gx = (row[i + 1] - row[i - 1]) / (2.0 * sp[0]);
          const double gy = (row[i + c0] - row[i - c0]) / (2.0 * sp[1]);
          const double gz = (row[i + c0 * c1] - row[i - c0 * c1]) / (2.0 * sp[2]);
          if (gx * gx + gy * gy + gz * gz >= tau * tau)
          {
            found = true;
            break;
          }
        }
      }
    }
    if (!found)
    {
      itkExceptionMacro(<< "LC2: the CT has no bone interface (no gradient of at least " << tau
                        << " HU/mm): nothing for the ultrasound simulation to reflect");
    }
  }

  m_Kernel = spinereg::UltrasoundSimulationKernel();
  m_Kernel.SetCT(m_MovingImage);
  m_Kernel.SetGrid(m_EvalSize, m_EvalOrigin, m_EvalSpacing, m_FixedImage->GetDirection());
  m_Kernel.SetProbe(m_ProbeGeometry);
  auto p = m_SimulationParameters;
  p.BoneGradientThreshold /= s;
  m_Kernel.SetParameters(p);
  m_Kernel.SetMask(&m_EvalMask);
  auto threader = MultiThreaderBase::New();
  if (m_MaximumNumberOfThreads > 0)
  {
    threader->SetMaximumNumberOfThreads(m_MaximumNumberOfThreads);
    threader->SetNumberOfWorkUnits(m_MaximumNumberOfThreads);
  }
  m_Kernel.SetMultiThreader(threader);
  m_Kernel.Prepare();
  m_Initialized = true;

  // The initial pose must overlap.
  spinereg::LC2Moments mom;
  m_Kernel.Run(m_MovingTransform, nullptr, nullptr, nullptr, m_EvalU.data(), &mom);
  if (mom.GetTotalCount() == 0.0)
  {
    m_Initialized = false;
    itkExceptionMacro(<< "LC2: no overlap between the ultrasound field of view and the CT at the initial pose");
  }
}

double
LC2Metric::PatchLC2() const
{
  const long          n[3] = { static_cast<long>(m_EvalSize[0]),
                               static_cast<long>(m_EvalSize[1]),
                               static_cast<long>(m_EvalSize[2]) };
  const SizeValueType nv = static_cast<SizeValueType>(n[0]) * n[1] * n[2];
  m_Channels.assign(NumberOfChannels * nv, 0.0f);
  const float pShift = static_cast<float>(m_SimulationParameters.MappedCTOffset);
  const float uShift = static_cast<float>(m_UMean);
  for (SizeValueType v = 0; v < nv; ++v)
  {
    const unsigned char c = m_BufLabel[v];
    if (c == spinereg::UltrasoundOutside)
    {
      continue;
    }
    const float u = m_EvalU[v] - uShift;
    float *     ch = m_Channels.data() + v;
    if (c == spinereg::UltrasoundNormal)
    {
      const float p = m_BufP[v] - pShift, r = m_BufR[v];
      ch[0] = 1.0f;
      ch[nv] = p;
      ch[2 * nv] = r;
      ch[3 * nv] = p * p;
      ch[4 * nv] = p * r;
      ch[5 * nv] = r * r;
      ch[6 * nv] = u;
      ch[7 * nv] = u * p;
      ch[8 * nv] = u * r;
      ch[9 * nv] = u * u;
    }
    else if (c == spinereg::UltrasoundOccluded)
    {
      ch[10 * nv] = 1.0f;
      ch[11 * nv] = u;
      ch[12 * nv] = u * u;
    }
    else
    {
      ch[13 * nv] = 1.0f;
      ch[14 * nv] = u;
      ch[15 * nv] = u * u;
    }
  }
  auto threader = MultiThreaderBase::New();
  if (m_MaximumNumberOfThreads > 0)
  {
    threader->SetMaximumNumberOfThreads(m_MaximumNumberOfThreads);
    threader->SetNumberOfWorkUnits(m_MaximumNumberOfThreads);
  }
  const long r = m_PatchRadius;
  for (unsigned c = 0; c < NumberOfChannels; ++c)
  {
    for (unsigned axis = 0; axis < 3; ++axis)
    {
      BoxFilterAxis(m_Channels.data() + c * nv, n, axis, r, threader);
    }
  }
  const long          stride = m_PatchStride > 0 ? m_PatchStride : std::max(1L, r);
  const double        minCount = 0.5 * std::pow(2.0 * r + 1.0, 3);
  const double        uMax = m_UMax - m_UMean;
  const long          nz = (n[2] + stride - 1) / stride;
  std::vector<double> sw(nz, 0.0), swl(nz, 0.0);
  threader->ParallelizeArray(
    0,
    static_cast<SizeValueType>(nz),
    [&](SizeValueType zi) {
      const long k = static_cast<long>(zi) * stride;
      for (long j = 0; j < n[1]; j += stride)
      {
        for (long i = 0; i < n[0]; i += stride)
        {
          const SizeValueType  v = i + n[0] * (j + n[1] * k);
          const float *        ch = m_Channels.data() + v;
          spinereg::LC2Moments m;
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
          const auto res = spinereg::ComputeLC2FromMoments(m, uMax, 1e-6);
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
  double a = 0.0, b = 0.0;
  for (long z = 0; z < nz; ++z)
  {
    a += sw[z];
    b += swl[z];
  }
  return a > 0.0 ? b / a : 0.0;
}

double
LC2Metric::BoneValue(const spinereg::LC2Moments & m) const
{
  if (m_FitBoneInterfaceValue && m.BoneN > 0.0)
  {
    return m.BoneSU / m.BoneN;
  }
  return m_UMax;
}

LC2Metric::MeasureType
LC2Metric::GetValue() const
{
  if (!m_Initialized)
  {
    itkExceptionMacro(<< "LC2: Initialize() has not been called (or failed)");
  }
  ++m_NumberOfEvaluations;
  spinereg::LC2Moments mom;
  if (m_UsePatchLC2)
  {
    const SizeValueType nv = m_Kernel.GetNumberOfVoxels();
    m_BufR.resize(nv);
    m_BufP.resize(nv);
    m_BufLabel.resize(nv);
    m_Kernel.Run(m_MovingTransform, m_BufR.data(), m_BufP.data(), m_BufLabel.data(), m_EvalU.data(), &mom);
  }
  else
  {
    m_Kernel.Run(m_MovingTransform, nullptr, nullptr, nullptr, m_EvalU.data(), &mom);
  }
  m_LastNoOverlap = false;
  const double needed = std::max(1.0, m_MinimumOverlapFraction * m_Kernel.GetNumberOfMaskVoxels());
  if (mom.GetTotalCount() < needed)
  {
    m_LastNoOverlap = true;
    m_LastResult = spinereg::LC2Result();
    return m_NoOverlapValue;
  }
  m_LastResult = spinereg::ComputeLC2FromMoments(mom, BoneValue(mom));
  if (!m_LastResult.Valid)
  {
    m_LastNoOverlap = true;
    return m_NoOverlapValue;
  }
  if (m_UsePatchLC2)
  {
    m_LastResult.LC2 = PatchLC2();
  }
  return -m_LastResult.LC2;
}

void
LC2Metric::GetDerivative(DerivativeType & derivative) const
{
  MeasureType value;
  GetValueAndDerivative(value, derivative);
}

void
LC2Metric::GetValueAndDerivative(MeasureType & value, DerivativeType & derivative) const
{
  const NumberOfParametersType np = GetNumberOfParameters();
  const ParametersType         p0 = m_MovingTransform->GetParameters();
  derivative.SetSize(np);
  ParametersType p = p0;
  for (NumberOfParametersType i = 0; i < np; ++i)
  {
    const double h = (m_ParameterSteps.size() == np) ? m_ParameterSteps[i] : m_FiniteDifferenceStep;
    p[i] = p0[i] + h;
    m_MovingTransform->SetParameters(p);
    const double fp = GetValue();
    p[i] = p0[i] - h;
    m_MovingTransform->SetParameters(p);
    const double fm = GetValue();
    p[i] = p0[i];
    // ITK v4 convention: the derivative points downhill (optimisers add it).
    derivative[i] = -(fp - fm) / (2.0 * h);
  }
  m_MovingTransform->SetParameters(p0);
  value = GetValue();
}

LC2Metric::NumberOfParametersType
LC2Metric::GetNumberOfParameters() const
{
  return m_MovingTransform ? m_MovingTransform->GetNumberOfParameters() : 0;
}

LC2Metric::NumberOfParametersType
LC2Metric::GetNumberOfLocalParameters() const
{
  return GetNumberOfParameters();
}

void
LC2Metric::SetParameters(ParametersType & params)
{
  if (!m_MovingTransform)
  {
    itkExceptionMacro(<< "LC2: no moving transform set");
  }
  m_MovingTransform->SetParameters(params);
}

const LC2Metric::ParametersType &
LC2Metric::GetParameters() const
{
  if (!m_MovingTransform)
  {
    itkExceptionMacro(<< "LC2: no moving transform set");
  }
  return m_MovingTransform->GetParameters();
}

void
LC2Metric::UpdateTransformParameters(const DerivativeType & derivative, ParametersValueType factor)
{
  if (!m_MovingTransform)
  {
    itkExceptionMacro(<< "LC2: no moving transform set");
  }
  m_MovingTransform->UpdateTransformParameters(derivative, factor);
}

LC2Metric::FixedImageType::Pointer
LC2Metric::GetEvaluationUltrasound() const
{
  if (!m_Initialized)
  {
    itkExceptionMacro(<< "LC2: not initialised");
  }
  auto                       img = FixedImageType::New();
  FixedImageType::RegionType region;
  region.SetSize(m_EvalSize);
  img->SetRegions(region);
  img->SetOrigin(m_EvalOrigin);
  img->SetSpacing(m_EvalSpacing);
  img->SetDirection(m_FixedImage->GetDirection());
  img->Allocate();
  std::copy(m_EvalU.begin(), m_EvalU.end(), img->GetBufferPointer());
  return img;
}

LC2Metric::FixedImageType::Pointer
LC2Metric::ComputeSimulatedUltrasound() const
{
  auto                       img = GetEvaluationUltrasound();
  const SizeValueType        nv = m_Kernel.GetNumberOfVoxels();
  std::vector<float>         R(nv), P(nv);
  std::vector<unsigned char> L(nv);
  spinereg::LC2Moments       mom;
  m_Kernel.Run(m_MovingTransform, R.data(), P.data(), L.data(), m_EvalU.data(), &mom);
  const double bone = BoneValue(mom);
  const auto   res = spinereg::ComputeLC2FromMoments(mom, bone);
  float *      f = img->GetBufferPointer();
  for (SizeValueType v = 0; v < nv; ++v)
  {
    switch (L[v])
    {
      case spinereg::UltrasoundNormal:
        f[v] = static_cast<float>(res.Alpha * P[v] + res.Beta * R[v] + res.Gamma);
        break;
      case spinereg::UltrasoundOccluded:
        f[v] = static_cast<float>(res.Psi);
        break;
      case spinereg::UltrasoundBoneInterface:
        f[v] = static_cast<float>(bone);
        break;
      default:
        f[v] = 0.0f;
    }
  }
  return img;
}

void
LC2Metric::PrintSelf(std::ostream & os, Indent indent) const
{
  Superclass::PrintSelf(os, indent);
  os << indent << "FixedImage: " << m_FixedImage.GetPointer() << std::endl;
  os << indent << "MovingImage: " << m_MovingImage.GetPointer() << std::endl;
  os << indent << "FixedImageMask: " << m_FixedImageMask.GetPointer() << std::endl;
  os << indent << "MovingTransform: " << m_MovingTransform.GetPointer() << std::endl;
  os << indent << "EvaluationShrinkFactor: " << m_EvaluationShrinkFactor << std::endl;
  os << indent << "UsePatchLC2: " << m_UsePatchLC2 << std::endl;
  os << indent << "PatchRadius: " << m_PatchRadius << std::endl;
  os << indent << "PatchStride: " << m_PatchStride << std::endl;
  os << indent << "MinimumOverlapFraction: " << m_MinimumOverlapFraction << std::endl;
  os << indent << "FitBoneInterfaceValue: " << m_FitBoneInterfaceValue << std::endl;
  os << indent << "NoOverlapValue: " << m_NoOverlapValue << std::endl;
  os << indent << "FiniteDifferenceStep: " << m_FiniteDifferenceStep << std::endl;
  os << indent << "NumberOfEvaluations: " << m_NumberOfEvaluations << std::endl;
}
} // namespace itk
