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
  m_Threader = spinereg::MakeThreader(0);
}

void
LC2Metric::CopySettingsTo(Self * o) const
{
  spinereg::CopyLC2Settings(*this, *o);
  if (m_MovingTransform)
  {
    o->m_MovingTransform = m_MovingTransform->Clone();
  }
  o->m_ParameterSteps = m_ParameterSteps;
}

LightObject::Pointer
LC2Metric::InternalClone() const
{
  Pointer clone = Self::New();
  CopySettingsTo(clone);
  if (m_Initialized)
  {
    // Copy the prepared state instead of re-validating the inputs.
    clone->m_Evaluation.CopyPreparedState(m_Evaluation);
    clone->m_Evaluation.PrepareKernel(m_MovingImage,
                                      m_FixedImage->GetDirection(),
                                      m_ProbeGeometry,
                                      m_SimulationParameters,
                                      m_EvaluationShrinkFactor,
                                      clone->m_Threader);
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
    m_Threader = spinereg::MakeThreader(n);
    m_Evaluation.GetKernel().SetMultiThreader(m_Threader);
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
  spinereg::CheckImageIsUsable(m_MovingImage.GetPointer(), "CT");

  // Evaluation grid: blocks of s^3 ultrasound voxels.
  const unsigned s = m_EvaluationShrinkFactor;
  m_Evaluation.SetUltrasound(m_FixedImage, m_FixedImageMask, m_ProbeGeometry, s, "LC2");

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

  m_Evaluation.PrepareKernel(
    m_MovingImage, m_FixedImage->GetDirection(), m_ProbeGeometry, m_SimulationParameters, s, m_Threader);
  m_Evaluation.ComputeFieldOfViewTotals();
  if (m_UseIntensityGradientPatchLC2)
  {
    m_Evaluation.PrepareIntensityGradientPatches(
      m_PatchRadius, m_PatchStride, m_PatchGradientFeatures, m_ProbeGeometry, m_PatchEchoDepth);
  }
  m_Initialized = true;

  // The initial pose must overlap.
  spinereg::LC2Moments mom;
  m_Evaluation.GetKernel().Run(m_MovingTransform, nullptr, nullptr, nullptr, m_Evaluation.GetGrid().U.data(), &mom);
  if (mom.GetTotalCount() == 0.0)
  {
    m_Initialized = false;
    itkExceptionMacro(<< "LC2: no overlap between the ultrasound field of view and the CT at the initial pose");
  }
}

spinereg::LC2Evaluation::FitOptions
LC2Metric::GetFitOptions() const
{
  // Patch-wise LC2 here gives the bone-interface voxels max U (Gill 2009),
  // whatever FitBoneInterfaceValue says for the global fit.
  return spinereg::MakeLC2FitOptions(*this, false);
}

LC2Metric::MeasureType
LC2Metric::GetValue() const
{
  if (!m_Initialized)
  {
    itkExceptionMacro(<< "LC2: Initialize() has not been called (or failed)");
  }
  ++m_NumberOfEvaluations;
  auto & kernel = m_Evaluation.GetKernel();
  if (m_UseIntensityGradientPatchLC2)
  {
    const double covered = static_cast<double>(kernel.SampleCT(m_MovingTransform));
    m_LastResult = m_Evaluation.FitIntensityGradientPatches(
      kernel.GetSampledHU(), covered, m_MinimumOverlapFraction, m_Threader, m_LastNoOverlap);
    return m_LastNoOverlap ? m_NoOverlapValue : -m_LastResult.LC2;
  }
  spinereg::LC2Moments mom;
  const auto           buffers = m_Evaluation.GetSimulationBuffers(m_UsePatchLC2);
  kernel.Run(m_MovingTransform, buffers.R, buffers.P, buffers.Labels, m_Evaluation.GetGrid().U.data(), &mom);
  m_LastResult = m_Evaluation.Fit(mom, GetFitOptions(), m_Threader, m_LastNoOverlap);
  return m_LastNoOverlap ? m_NoOverlapValue : -m_LastResult.LC2;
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
  const ParametersType         p0 = m_MovingTransform->GetParameters();
  const NumberOfParametersType np = p0.GetSize();
  spinereg::CentralDifferenceDerivative(
    p0,
    [this](const ParametersType & p) { m_MovingTransform->SetParameters(p); },
    [this] { return GetValue(); },
    [this, np](NumberOfParametersType i) {
      return (m_ParameterSteps.size() == np) ? m_ParameterSteps[i] : m_FiniteDifferenceStep;
    },
    derivative);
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
  const auto &               grid = m_Evaluation.GetGrid();
  auto                       img = FixedImageType::New();
  FixedImageType::RegionType region;
  region.SetSize(grid.Size);
  img->SetRegions(region);
  img->SetOrigin(grid.Origin);
  img->SetSpacing(grid.Spacing);
  img->SetDirection(m_FixedImage->GetDirection());
  img->Allocate();
  std::copy(grid.U.begin(), grid.U.end(), img->GetBufferPointer());
  return img;
}

LC2Metric::FixedImageType::Pointer
LC2Metric::ComputeSimulatedUltrasound() const
{
  auto                       img = GetEvaluationUltrasound();
  const SizeValueType        nv = m_Evaluation.GetKernel().GetNumberOfVoxels();
  std::vector<float>         R(nv), P(nv);
  std::vector<unsigned char> L(nv);
  spinereg::LC2Moments       mom;
  m_Evaluation.GetKernel().Run(m_MovingTransform, R.data(), P.data(), L.data(), m_Evaluation.GetGrid().U.data(), &mom);
  if (m_ScoreWholeFieldOfView)
  {
    m_Evaluation.SetFieldOfViewTotals(mom);
  }
  const double bone = m_Evaluation.GetBoneValue(mom, m_FitBoneInterfaceValue);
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
  spinereg::PrintLC2Settings(*this, os, indent);
  os << indent << "MovingTransform: " << m_MovingTransform.GetPointer() << std::endl;
}
} // namespace itk
