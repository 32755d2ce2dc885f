/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkLC2Metric.h"
#include "itkSpineRegThreading.h"

#include "itkPatchLC2.h"

#include "itkSpineRegIO.h"
#include "itkSpineRegLabelUtilities.h"

#include <algorithm>
#include <cmath>

namespace itk
{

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
  o->m_UseIntensityGradientPatchLC2 = m_UseIntensityGradientPatchLC2;
  o->m_PatchGradientFeatures = m_PatchGradientFeatures;
  o->m_PatchRadius = m_PatchRadius;
  o->m_PatchStride = m_PatchStride;
  o->m_MinimumOverlapFraction = m_MinimumOverlapFraction;
  o->m_FitBoneInterfaceValue = m_FitBoneInterfaceValue;
  o->m_ScoreWholeFieldOfView = m_ScoreWholeFieldOfView;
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
    clone->m_FieldOfViewN = m_FieldOfViewN;
    clone->m_FieldOfViewSU = m_FieldOfViewSU;
    clone->m_FieldOfViewSUU = m_FieldOfViewSUU;
    clone->m_IntensityGradientPatches = m_IntensityGradientPatches;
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

void
LC2Metric::SetMaximumNumberOfThreads(unsigned int n)
{
  if (n != m_MaximumNumberOfThreads)
  {
    m_MaximumNumberOfThreads = n;
    m_Kernel.SetMultiThreader(spinereg::MakeThreader(n));
    m_PatchThreader = spinereg::MakeThreader(n);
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
  m_Kernel.ComputeFieldOfViewTotals(m_EvalU.data(), m_FieldOfViewN, m_FieldOfViewSU, m_FieldOfViewSUU);
  if (m_UseIntensityGradientPatchLC2)
  {
    const long n[3] = { static_cast<long>(m_EvalSize[0]),
                        static_cast<long>(m_EvalSize[1]),
                        static_cast<long>(m_EvalSize[2]) };
    m_IntensityGradientPatches.Prepare(
      n, m_Kernel.GetGradientMatrix(), m_EvalU, m_Kernel.GetFieldOfViewMask(), m_PatchRadius, m_PatchStride);
    const auto   d = m_ProbeGeometry.GetCentralBeamDirection();
    const double beam[3] = { d[0], d[1], d[2] };
    m_IntensityGradientPatches.SetGradientFeatures(m_PatchGradientFeatures, beam);
  }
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
  const long n[3] = { static_cast<long>(m_EvalSize[0]),
                      static_cast<long>(m_EvalSize[1]),
                      static_cast<long>(m_EvalSize[2]) };
  auto       threader = MultiThreaderBase::New();
  if (m_MaximumNumberOfThreads > 0)
  {
    threader->SetMaximumNumberOfThreads(m_MaximumNumberOfThreads);
    threader->SetNumberOfWorkUnits(m_MaximumNumberOfThreads);
  }
  return spinereg::ComputePatchLC2(m_EvalU.data(),
                                   m_BufP.data(),
                                   m_BufR.data(),
                                   m_BufLabel.data(),
                                   n,
                                   static_cast<float>(m_SimulationParameters.MappedCTOffset),
                                   static_cast<float>(m_UMean),
                                   m_PatchRadius,
                                   m_PatchStride,
                                   m_UMax - m_UMean,
                                   threader,
                                   m_Channels);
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
  if (m_UseIntensityGradientPatchLC2)
  {
    const double covered = static_cast<double>(m_Kernel.SampleCT(m_MovingTransform));
    m_LastNoOverlap = covered < std::max(1.0, m_MinimumOverlapFraction * m_Kernel.GetNumberOfMaskVoxels());
    m_LastResult = spinereg::LC2Result();
    if (m_LastNoOverlap)
    {
      return m_NoOverlapValue;
    }
    if (!m_PatchThreader)
    {
      m_PatchThreader = spinereg::MakeThreader(m_MaximumNumberOfThreads);
    }
    m_LastResult.LC2 = m_IntensityGradientPatches.Evaluate(m_Kernel.GetSampledHU(), m_PatchThreader);
    m_LastResult.NumberOfVoxels = covered;
    m_LastResult.Valid = true;
    return -m_LastResult.LC2;
  }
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
  if (m_ScoreWholeFieldOfView)
  {
    mom.SetFieldOfViewTotals(m_FieldOfViewN, m_FieldOfViewSU, m_FieldOfViewSUU);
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
  if (m_ScoreWholeFieldOfView)
  {
    mom.SetFieldOfViewTotals(m_FieldOfViewN, m_FieldOfViewSU, m_FieldOfViewSUU);
  }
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
  os << indent << "UseIntensityGradientPatchLC2: " << m_UseIntensityGradientPatchLC2 << std::endl;
  os << indent << "PatchGradientFeatures: " << static_cast<int>(m_PatchGradientFeatures) << std::endl;
  os << indent << "ScoreWholeFieldOfView: " << m_ScoreWholeFieldOfView << std::endl;
  os << indent << "PatchRadius: " << m_PatchRadius << std::endl;
  os << indent << "PatchStride: " << m_PatchStride << std::endl;
  os << indent << "MinimumOverlapFraction: " << m_MinimumOverlapFraction << std::endl;
  os << indent << "FitBoneInterfaceValue: " << m_FitBoneInterfaceValue << std::endl;
  os << indent << "NoOverlapValue: " << m_NoOverlapValue << std::endl;
  os << indent << "FiniteDifferenceStep: " << m_FiniteDifferenceStep << std::endl;
  os << indent << "NumberOfEvaluations: " << m_NumberOfEvaluations << std::endl;
}
} // namespace itk
