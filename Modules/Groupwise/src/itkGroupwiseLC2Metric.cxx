/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkGroupwiseLC2Metric.h"
#include "itkSpineRegThreading.h"

#include "itkPatchLC2.h"

#include "itkSpineRegIO.h"
#include "itkSpineRegLabelUtilities.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace itk
{
GroupwiseLC2Metric::GroupwiseLC2Metric()
{
  m_EvalOrigin.Fill(0.0);
  m_EvalSpacing.Fill(1.0);
  m_Threader = spinereg::MakeThreader(0);
}

void
GroupwiseLC2Metric::SetMaximumNumberOfThreads(unsigned int n)
{
  if (n != m_MaximumNumberOfThreads)
  {
    m_MaximumNumberOfThreads = n;
    m_Threader = spinereg::MakeThreader(n);
    m_Kernel.SetMultiThreader(m_Threader);
    this->Modified();
  }
}

void
GroupwiseLC2Metric::PrepareKernel()
{
  m_Kernel = spinereg::UltrasoundSimulationKernel();
  m_Kernel.SetCT(m_MovingImage);
  m_Kernel.SetGrid(m_EvalSize, m_EvalOrigin, m_EvalSpacing, m_FixedImage->GetDirection());
  m_Kernel.SetProbe(m_ProbeGeometry);
  auto p = m_SimulationParameters;
  p.BoneGradientThreshold /= m_EvaluationShrinkFactor;
  m_Kernel.SetParameters(p);
  m_Kernel.SetMask(&m_EvalMask);
  m_Kernel.SetMultiThreader(m_Threader);
  m_Kernel.Prepare();
  const SizeValueType n = m_Kernel.GetNumberOfVoxels();
  m_HU.assign(n, 0.0f);
  m_Overlap.assign(n, 0);
}

void
GroupwiseLC2Metric::Initialize()
{
  m_Initialized = false;
  if (!m_FixedImage)
  {
    itkExceptionMacro(<< "groupwise LC2: no ultrasound (fixed) image set");
  }
  if (!m_MovingImage)
  {
    itkExceptionMacro(<< "groupwise LC2: no CT (moving) image set");
  }
  if (!m_LabelImage)
  {
    itkExceptionMacro(<< "groupwise LC2: no vertebra label map set");
  }
  if (!m_Parameterization || m_Parameterization->GetNumberOfBlocks() == 0)
  {
    itkExceptionMacro(<< "groupwise LC2: no per-vertebra blocks set");
  }
  spinereg::CheckImageIsUsable(m_FixedImage.GetPointer(), "ultrasound volume");
  m_ProbeGeometry.Validate();
  const auto usRegion = m_FixedImage->GetBufferedRegion();
  if (usRegion != m_FixedImage->GetLargestPossibleRegion())
  {
    itkExceptionMacro(<< "groupwise LC2: the ultrasound volume must be fully buffered");
  }
  if (m_FixedImageMask)
  {
    spinereg::CheckLabelMapMatches(m_FixedImage.GetPointer(), m_FixedImageMask.GetPointer());
  }
  {
    auto grid =
      spinereg::MakeLC2EvaluationGrid(m_FixedImage, m_FixedImageMask, m_EvaluationShrinkFactor, "groupwise LC2");
    m_EvalSize = grid.Size;
    m_EvalOrigin = grid.Origin;
    m_EvalSpacing = grid.Spacing;
    m_EvalU = std::move(grid.U);
    m_EvalMask = std::move(grid.Mask);
    m_UMax = grid.UMax;
    m_UMean = grid.UMean;
  }

  m_Compositor = VertebraCompositingFilter::New();
  m_Compositor->SetCT(m_MovingImage);
  m_Compositor->SetLabelImage(m_LabelImage);
  m_Compositor->SetParameterization(m_Parameterization);
  m_Compositor->SetOutputGrid(m_EvalSize, m_EvalOrigin, m_EvalSpacing, m_FixedImage->GetDirection());
  m_Compositor->SetBoxMarginMM(m_BoxMarginMM);
  m_Compositor->SetFillValue(m_FillValue);
  m_Compositor->SetAutomaticFillValue(m_AutomaticFillValue);
  m_Compositor->SetBackgroundTransform(m_BackgroundTransform);
  m_Compositor->SetTissueShellMM(m_TissueShellMM);
  m_Compositor->Prepare();
  PrepareKernel();
  m_Kernel.ComputeFieldOfViewTotals(m_EvalU.data(), m_FieldOfViewN, m_FieldOfViewSU, m_FieldOfViewSUU);
  if (m_UseIntensityGradientPatchLC2)
  {
    const long n[3] = { static_cast<long>(m_EvalSize[0]),
                        static_cast<long>(m_EvalSize[1]),
                        static_cast<long>(m_EvalSize[2]) };
    m_IntensityGradientPatches = spinereg::IntensityGradientPatchLC2();
    m_IntensityGradientPatches.Prepare(
      n, m_Kernel.GetGradientMatrix(), m_EvalU, m_Kernel.GetFieldOfViewMask(), m_PatchRadius, m_PatchStride);
    const auto   d = m_ProbeGeometry.GetCentralBeamDirection();
    const double beam[3] = { d[0], d[1], d[2] };
    m_IntensityGradientPatches.SetGradientFeatures(m_PatchGradientFeatures, beam);
    if (m_PatchRegionMarginMM > 0.0)
    {
      m_IntensityGradientPatches.RestrictPatches(VertebraNeighbourhood());
    }
  }
  m_Initialized = true;

  const double v = GetValue();
  (void)v;
  if (m_LastResult.NumberOfVoxels == 0.0 && m_LastNoOverlap)
  {
    // Distinguish "no overlap at all" (bad input) from "too little" (allowed during the search).
    spinereg::LC2Moments                              mom;
    std::vector<const spinereg::RigidTransformType *> t;
    for (unsigned b = 0; b < m_Parameterization->GetNumberOfBlocks(); ++b)
    {
      t.push_back(m_Parameterization->GetTransform(b));
    }
    m_Compositor->Composite(
      t,
      m_HU.data(),
      m_Overlap.data(),
      [this](SizeValueType row, int & lo, int & hi) { m_Kernel.GetRowRange(row, lo, hi); },
      m_Threader);
    m_Kernel.RunOnSampledCT(m_HU.data(), m_Overlap.data(), nullptr, nullptr, nullptr, m_EvalU.data(), &mom);
    if (mom.GetTotalCount() == 0.0 && CountCoveredFieldOfViewVoxels() == 0)
    {
      m_Initialized = false;
      itkExceptionMacro(
        << "groupwise LC2: no overlap between the ultrasound field of view and the CT at the initial pose");
    }
  }
  m_NumberOfEvaluations = 0;
}

GroupwiseLC2Metric::MeasureType
GroupwiseLC2Metric::GetValue() const
{
  if (!m_Initialized)
  {
    itkExceptionMacro(<< "groupwise LC2: Initialize() has not been called (or failed)");
  }
  ++m_NumberOfEvaluations;
  std::vector<const spinereg::RigidTransformType *> t;
  for (unsigned b = 0; b < m_Parameterization->GetNumberOfBlocks(); ++b)
  {
    t.push_back(m_Parameterization->GetTransform(b));
  }
  m_Compositor->Composite(
    t,
    m_HU.data(),
    m_Overlap.data(),
    [this](SizeValueType row, int & lo, int & hi) { m_Kernel.GetRowRange(row, lo, hi); },
    m_Threader);
  const double needed = std::max(1.0, m_MinimumOverlapFraction * m_Kernel.GetNumberOfMaskVoxels());
  if (m_UseIntensityGradientPatchLC2)
  {
    // The patches of the composed CT (no simulation); the overlap as for the simulation.
    const double covered = static_cast<double>(CountCoveredFieldOfViewVoxels());
    m_LastResult = spinereg::LC2Result();
    m_LastNoOverlap = covered < needed;
    if (m_LastNoOverlap)
    {
      return m_NoOverlapValue;
    }
    m_LastResult.LC2 = m_IntensityGradientPatches.Evaluate(m_HU.data(), m_Threader);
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
    m_Kernel.RunOnSampledCT(
      m_HU.data(), m_Overlap.data(), m_BufR.data(), m_BufP.data(), m_BufLabel.data(), m_EvalU.data(), &mom);
  }
  else
  {
    m_Kernel.RunOnSampledCT(m_HU.data(), m_Overlap.data(), nullptr, nullptr, nullptr, m_EvalU.data(), &mom);
  }
  m_LastNoOverlap = false;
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
  const double bone = (m_FitBoneInterfaceValue && mom.BoneN > 0.0) ? mom.BoneSU / mom.BoneN : m_UMax;
  m_LastResult = spinereg::ComputeLC2FromMoments(mom, bone);
  if (!m_LastResult.Valid)
  {
    m_LastNoOverlap = true;
    return m_NoOverlapValue;
  }
  if (m_UsePatchLC2)
  {
    m_LastResult.LC2 = PatchLC2(bone);
  }
  return -m_LastResult.LC2;
}

double
GroupwiseLC2Metric::PatchLC2(double bone) const
{
  const long n[3] = { static_cast<long>(m_EvalSize[0]),
                      static_cast<long>(m_EvalSize[1]),
                      static_cast<long>(m_EvalSize[2]) };
  return spinereg::ComputePatchLC2(m_EvalU.data(),
                                   m_BufP.data(),
                                   m_BufR.data(),
                                   m_BufLabel.data(),
                                   n,
                                   static_cast<float>(m_SimulationParameters.MappedCTOffset),
                                   static_cast<float>(m_UMean),
                                   m_PatchRadius,
                                   m_PatchStride,
                                   bone - m_UMean,
                                   m_Threader,
                                   m_Channels);
}

std::vector<unsigned char>
GroupwiseLC2Metric::VertebraNeighbourhood() const
{
  const auto &               fov = m_Kernel.GetFieldOfViewMask();
  std::vector<unsigned char> region(fov.size(), 0);
  const auto                 infos = spinereg::ComputeLabelInfo(m_LabelImage);
  const auto                 ctSpacing = m_MovingImage->GetSpacing();
  const auto &               dir = m_FixedImage->GetDirection();
  const long                 n0 = static_cast<long>(m_EvalSize[0]), n1 = static_cast<long>(m_EvalSize[1]),
             n2 = static_cast<long>(m_EvalSize[2]);
  for (unsigned b = 0; b < m_Parameterization->GetNumberOfBlocks(); ++b)
  {
    const int  label = m_Parameterization->GetLabel(b);
    const auto it =
      std::find_if(infos.begin(), infos.end(), [label](const spinereg::LabelInfo & i) { return i.Label == label; });
    if (it == infos.end())
    {
      continue;
    }
    double lo[3], hi[3];
    for (unsigned d = 0; d < 3; ++d)
    {
      const double m = m_PatchRegionMarginMM / ctSpacing[d];
      lo[d] = it->LowerIndex[d] - m;
      hi[d] = it->UpperIndex[d] + m;
    }
    const auto * t = m_Parameterization->GetTransform(b);
    for (long i2 = 0; i2 < n2; ++i2)
    {
      for (long i1 = 0; i1 < n1; ++i1)
      {
        for (long i0 = 0; i0 < n0; ++i0)
        {
          const size_t v = static_cast<size_t>(i0 + n0 * (i1 + n1 * i2));
          if (!fov[v] || region[v])
          {
            continue;
          }
          Point<double, 3> p;
          const double     ix[3] = { double(i0), double(i1), double(i2) };
          for (unsigned r = 0; r < 3; ++r)
          {
            p[r] = m_EvalOrigin[r];
            for (unsigned c = 0; c < 3; ++c)
            {
              p[r] += dir[r][c] * m_EvalSpacing[c] * ix[c];
            }
          }
          const auto q = m_MovingImage->TransformPhysicalPointToContinuousIndex<double>(t->TransformPoint(p));
          bool       inside = true;
          for (unsigned d = 0; d < 3; ++d)
          {
            inside = inside && q[d] >= lo[d] && q[d] <= hi[d];
          }
          region[v] = inside ? 1 : 0;
        }
      }
    }
  }
  return region;
}

SizeValueType
GroupwiseLC2Metric::CountCoveredFieldOfViewVoxels() const
{
  const auto &  fov = m_Kernel.GetFieldOfViewMask();
  SizeValueType n = 0;
  for (size_t i = 0; i < fov.size(); ++i)
  {
    n += (fov[i] && m_Overlap[i]) ? 1 : 0;
  }
  return n;
}

spinereg::CTImageType::Pointer
GroupwiseLC2Metric::ComputeComposite() const
{
  if (!m_Initialized)
  {
    itkExceptionMacro(<< "groupwise LC2: not initialised");
  }
  auto                              img = spinereg::CTImageType::New();
  spinereg::CTImageType::RegionType region;
  region.SetSize(m_EvalSize);
  img->SetRegions(region);
  img->SetOrigin(m_EvalOrigin);
  img->SetSpacing(m_EvalSpacing);
  img->SetDirection(m_FixedImage->GetDirection());
  img->Allocate();
  std::vector<const spinereg::RigidTransformType *> t;
  for (unsigned b = 0; b < m_Parameterization->GetNumberOfBlocks(); ++b)
  {
    t.push_back(m_Parameterization->GetTransform(b));
  }
  m_Compositor->Composite(
    t, img->GetBufferPointer(), nullptr, VertebraCompositingFilter::RowRangeFunctionType(), m_Threader);
  return img;
}

void
GroupwiseLC2Metric::GetDerivative(DerivativeType & derivative) const
{
  MeasureType value;
  GetValueAndDerivative(value, derivative);
}

void
GroupwiseLC2Metric::GetValueAndDerivative(MeasureType & value, DerivativeType & derivative) const
{
  const NumberOfParametersType np = GetNumberOfParameters();
  const ParametersType         p0 = m_Parameterization->GetParameters();
  derivative.SetSize(np);
  ParametersType p = p0;
  const double   h = m_FiniteDifferenceStep;
  for (NumberOfParametersType i = 0; i < np; ++i)
  {
    p[i] = p0[i] + h;
    m_Parameterization->SetParameters(p);
    const double fp = GetValue();
    p[i] = p0[i] - h;
    m_Parameterization->SetParameters(p);
    const double fm = GetValue();
    p[i] = p0[i];
    derivative[i] = -(fp - fm) / (2.0 * h);
  }
  m_Parameterization->SetParameters(p0);
  value = GetValue();
}

LightObject::Pointer
GroupwiseLC2Metric::InternalClone() const
{
  Pointer c = Self::New();
  c->m_FixedImage = m_FixedImage;
  c->m_MovingImage = m_MovingImage;
  c->m_LabelImage = m_LabelImage;
  c->m_FixedImageMask = m_FixedImageMask;
  c->m_Parameterization = m_Parameterization ? m_Parameterization->DeepCopy() : nullptr;
  c->m_ProbeGeometry = m_ProbeGeometry;
  c->m_SimulationParameters = m_SimulationParameters;
  c->m_EvaluationShrinkFactor = m_EvaluationShrinkFactor;
  c->m_MinimumOverlapFraction = m_MinimumOverlapFraction;
  c->m_NoOverlapValue = m_NoOverlapValue;
  c->m_FitBoneInterfaceValue = m_FitBoneInterfaceValue;
  c->m_UsePatchLC2 = m_UsePatchLC2;
  c->m_UseIntensityGradientPatchLC2 = m_UseIntensityGradientPatchLC2;
  c->m_PatchGradientFeatures = m_PatchGradientFeatures;
  c->m_ScoreWholeFieldOfView = m_ScoreWholeFieldOfView;
  c->m_PatchRegionMarginMM = m_PatchRegionMarginMM;
  c->m_PatchRadius = m_PatchRadius;
  c->m_PatchStride = m_PatchStride;
  c->m_BoxMarginMM = m_BoxMarginMM;
  c->m_TissueShellMM = m_TissueShellMM;
  c->m_FillValue = m_FillValue;
  c->m_AutomaticFillValue = m_AutomaticFillValue;
  c->m_BackgroundTransform = m_BackgroundTransform;
  c->m_FiniteDifferenceStep = m_FiniteDifferenceStep;
  c->SetMaximumNumberOfThreads(m_MaximumNumberOfThreads);
  if (m_Initialized)
  {
    c->m_EvalSize = m_EvalSize;
    c->m_EvalOrigin = m_EvalOrigin;
    c->m_EvalSpacing = m_EvalSpacing;
    c->m_EvalU = m_EvalU;
    c->m_EvalMask = m_EvalMask;
    c->m_UMax = m_UMax;
    c->m_UMean = m_UMean;
    c->m_FieldOfViewN = m_FieldOfViewN;
    c->m_FieldOfViewSU = m_FieldOfViewSU;
    c->m_FieldOfViewSUU = m_FieldOfViewSUU;
    c->m_IntensityGradientPatches = m_IntensityGradientPatches;
    c->m_Compositor = m_Compositor; // prepared and read-only: shared
    c->PrepareKernel();
    c->m_Initialized = true;
  }
  return c.GetPointer();
}

void
GroupwiseLC2Metric::PrintSelf(std::ostream & os, Indent indent) const
{
  Superclass::PrintSelf(os, indent);
  os << indent << "FixedImage: " << m_FixedImage.GetPointer() << std::endl;
  os << indent << "MovingImage: " << m_MovingImage.GetPointer() << std::endl;
  os << indent << "LabelImage: " << m_LabelImage.GetPointer() << std::endl;
  os << indent << "EvaluationShrinkFactor: " << m_EvaluationShrinkFactor << std::endl;
  os << indent << "MinimumOverlapFraction: " << m_MinimumOverlapFraction << std::endl;
  os << indent << "NoOverlapValue: " << m_NoOverlapValue << std::endl;
  os << indent << "BoxMarginMM: " << m_BoxMarginMM << std::endl;
  os << indent << "UsePatchLC2: " << m_UsePatchLC2 << std::endl;
  os << indent << "UseIntensityGradientPatchLC2: " << m_UseIntensityGradientPatchLC2 << std::endl;
  os << indent << "PatchGradientFeatures: " << static_cast<int>(m_PatchGradientFeatures) << std::endl;
  os << indent << "ScoreWholeFieldOfView: " << m_ScoreWholeFieldOfView << std::endl;
  os << indent << "PatchRegionMarginMM: " << m_PatchRegionMarginMM << std::endl;
  os << indent << "PatchRadius: " << m_PatchRadius << std::endl;
  os << indent << "PatchStride: " << m_PatchStride << std::endl;
  os << indent << "NumberOfEvaluations: " << m_NumberOfEvaluations << std::endl;
}
} // namespace itk
