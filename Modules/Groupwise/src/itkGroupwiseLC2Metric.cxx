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
  m_Threader = spinereg::MakeThreader(0);
}

void
GroupwiseLC2Metric::SetMaximumNumberOfThreads(unsigned int n)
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
GroupwiseLC2Metric::SetVaryingBlock(int block)
{
  if (block != m_VaryingBlock)
  {
    m_VaryingBlock = std::max(-1, block);
    m_OthersParameters.clear();
    this->Modified();
  }
}

void
GroupwiseLC2Metric::PrepareKernel()
{
  m_Evaluation.PrepareKernel(m_MovingImage,
                             m_FixedImage->GetDirection(),
                             m_ProbeGeometry,
                             m_SimulationParameters,
                             m_EvaluationShrinkFactor,
                             m_Threader);
  const SizeValueType n = m_Evaluation.GetKernel().GetNumberOfVoxels();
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
  m_Evaluation.SetUltrasound(
    m_FixedImage, m_FixedImageMask, m_ProbeGeometry, m_EvaluationShrinkFactor, "groupwise LC2");
  const auto & grid = m_Evaluation.GetGrid();

  m_Compositor = VertebraCompositingFilter::New();
  m_Compositor->SetCT(m_MovingImage);
  m_Compositor->SetLabelImage(m_LabelImage);
  m_Compositor->SetParameterization(m_Parameterization);
  m_Compositor->SetOutputGrid(grid.Size, grid.Origin, grid.Spacing, m_FixedImage->GetDirection());
  m_Compositor->SetBoxMarginMM(m_BoxMarginMM);
  m_Compositor->SetFillValue(m_FillValue);
  m_Compositor->SetAutomaticFillValue(m_AutomaticFillValue);
  m_Compositor->SetBackgroundTransform(m_BackgroundTransform);
  m_Compositor->SetTissueShellMM(m_TissueShellMM);
  m_Compositor->Prepare();
  PrepareKernel();
  m_Evaluation.ComputeFieldOfViewTotals();
  if (m_UseIntensityGradientPatchLC2)
  {
    m_Evaluation.PrepareIntensityGradientPatches(
      m_PatchRadius, m_PatchStride, m_PatchGradientFeatures, m_ProbeGeometry, m_PatchEchoDepth);
    if (m_PatchRegionMarginMM > 0.0)
    {
      m_Evaluation.GetIntensityGradientPatches().RestrictPatches(VertebraNeighbourhood());
    }
  }
  m_Initialized = true;
  m_OthersParameters.clear();

  const double v = GetValue();
  (void)v;
  if (m_LastResult.NumberOfVoxels == 0.0 && m_LastNoOverlap)
  {
    // Distinguish "no overlap at all" (bad input) from "too little" (allowed during the search).
    spinereg::LC2Moments mom;
    CompositeBlocks();
    m_Evaluation.GetKernel().RunOnSampledCT(
      m_HU.data(), m_Overlap.data(), nullptr, nullptr, nullptr, m_Evaluation.GetGrid().U.data(), &mom);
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
  if (m_UseIntensityGradientPatchLC2 && m_BackgroundTransform && m_VaryingBlock >= 0 &&
      static_cast<unsigned>(m_VaryingBlock) < m_Parameterization->GetNumberOfBlocks())
  {
    return GetValueOfVaryingBlock();
  }
  CompositeBlocks();
  if (m_UseIntensityGradientPatchLC2)
  {
    // The patches of the composed CT (no simulation); the overlap as for the simulation.
    const double covered = static_cast<double>(CountCoveredFieldOfViewVoxels());
    m_LastResult = m_Evaluation.FitIntensityGradientPatches(
      m_HU.data(), covered, m_MinimumOverlapFraction, m_Threader, m_LastNoOverlap);
    return m_LastNoOverlap ? m_NoOverlapValue : -m_LastResult.LC2;
  }
  spinereg::LC2Moments mom;
  const auto           buffers = m_Evaluation.GetSimulationBuffers(m_UsePatchLC2);
  m_Evaluation.GetKernel().RunOnSampledCT(
    m_HU.data(), m_Overlap.data(), buffers.R, buffers.P, buffers.Labels, m_Evaluation.GetGrid().U.data(), &mom);
  m_LastResult = m_Evaluation.Fit(mom, GetFitOptions(), m_Threader, m_LastNoOverlap);
  return m_LastNoOverlap ? m_NoOverlapValue : -m_LastResult.LC2;
}

GroupwiseLC2Metric::MeasureType
GroupwiseLC2Metric::GetValueOfVaryingBlock() const
{
  const auto          block = static_cast<unsigned>(m_VaryingBlock);
  const unsigned      bs = VertebraRigidParameterization::BlockSize;
  const auto &        p = m_Parameterization->GetParameters();
  std::vector<double> others;
  others.reserve(p.size());
  for (unsigned i = 0; i < p.size(); ++i)
  {
    if (i / bs != block)
    {
      others.push_back(p[i]);
    }
  }
  const auto rowRange = [this](SizeValueType row, int & lo, int & hi) {
    m_Evaluation.GetKernel().GetRowRange(row, lo, hi);
  };
  const auto   transforms = BlockTransforms();
  const auto & patches = m_Evaluation.GetIntensityGradientPatches();
  if (m_OthersParameters.empty() || others != m_OthersParameters)
  {
    // The others have moved (or the search has just begun): their composite and its patches anew.
    m_Compositor->CompositeWithout(block, transforms, m_HU.data(), m_Overlap.data(), rowRange, m_Threader);
    m_OthersHU = m_HU;
    m_OthersOverlap = m_Overlap;
    m_OthersCovered = CountCoveredFieldOfViewVoxels();
    patches.EvaluateAndKeep(m_HU.data(), m_Threader);
    m_OthersParameters = others;
  }
  long changed[6];
  m_Compositor->AddBlock(block, transforms, m_HU.data(), m_Overlap.data(), rowRange, m_Threader, changed);
  // The covered field of view: the others' and the voxels the block adds in its box.
  const auto & fov = m_Evaluation.GetKernel().GetFieldOfViewMask();
  const long   n0 = static_cast<long>(m_Evaluation.GetGrid().Size[0]),
             n1 = static_cast<long>(m_Evaluation.GetGrid().Size[1]);
  SizeValueType covered = m_OthersCovered;
  for (long i2 = changed[2]; i2 < changed[5]; ++i2)
  {
    for (long i1 = changed[1]; i1 < changed[4]; ++i1)
    {
      const size_t row = static_cast<size_t>(n0) * (i1 + n1 * i2);
      for (size_t v = row + changed[0]; v < row + changed[3]; ++v)
      {
        covered += (fov[v] && m_Overlap[v] && !m_OthersOverlap[v]) ? 1 : 0;
      }
    }
  }
  m_LastResult = m_Evaluation.FitIntensityGradientPatches(
    m_HU.data(), static_cast<double>(covered), m_MinimumOverlapFraction, m_Threader, m_LastNoOverlap, changed);
  // Back to the others' composite for the next pose.
  for (long i2 = changed[2]; i2 < changed[5]; ++i2)
  {
    for (long i1 = changed[1]; i1 < changed[4]; ++i1)
    {
      const size_t row = static_cast<size_t>(n0) * (i1 + n1 * i2);
      std::copy(
        m_OthersHU.begin() + row + changed[0], m_OthersHU.begin() + row + changed[3], m_HU.begin() + row + changed[0]);
      std::copy(m_OthersOverlap.begin() + row + changed[0],
                m_OthersOverlap.begin() + row + changed[3],
                m_Overlap.begin() + row + changed[0]);
    }
  }
  return m_LastNoOverlap ? m_NoOverlapValue : -m_LastResult.LC2;
}

spinereg::LC2Evaluation::FitOptions
GroupwiseLC2Metric::GetFitOptions() const
{
  // Patch-wise LC2 gives the bone-interface voxels the global fit's value.
  return spinereg::MakeLC2FitOptions(*this, true);
}

std::vector<unsigned char>
GroupwiseLC2Metric::VertebraNeighbourhood() const
{
  const auto &               fov = m_Evaluation.GetKernel().GetFieldOfViewMask();
  std::vector<unsigned char> region(fov.size(), 0);
  const auto                 infos = spinereg::ComputeLabelInfo(m_LabelImage);
  const auto                 ctSpacing = m_MovingImage->GetSpacing();
  const auto &               dir = m_FixedImage->GetDirection();
  const auto &               grid = m_Evaluation.GetGrid();
  const long                 n0 = static_cast<long>(grid.Size[0]), n1 = static_cast<long>(grid.Size[1]),
             n2 = static_cast<long>(grid.Size[2]);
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
            p[r] = grid.Origin[r];
            for (unsigned c = 0; c < 3; ++c)
            {
              p[r] += dir[r][c] * grid.Spacing[c] * ix[c];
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

std::vector<const spinereg::RigidTransformType *>
GroupwiseLC2Metric::BlockTransforms() const
{
  std::vector<const spinereg::RigidTransformType *> t;
  for (unsigned b = 0; b < m_Parameterization->GetNumberOfBlocks(); ++b)
  {
    t.push_back(m_Parameterization->GetTransform(b));
  }
  return t;
}

void
GroupwiseLC2Metric::CompositeBlocks() const
{
  m_Compositor->Composite(
    BlockTransforms(),
    m_HU.data(),
    m_Overlap.data(),
    [this](SizeValueType row, int & lo, int & hi) { m_Evaluation.GetKernel().GetRowRange(row, lo, hi); },
    m_Threader);
}

SizeValueType
GroupwiseLC2Metric::CountCoveredFieldOfViewVoxels() const
{
  const auto &  fov = m_Evaluation.GetKernel().GetFieldOfViewMask();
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
  const auto &                      grid = m_Evaluation.GetGrid();
  auto                              img = spinereg::CTImageType::New();
  spinereg::CTImageType::RegionType region;
  region.SetSize(grid.Size);
  img->SetRegions(region);
  img->SetOrigin(grid.Origin);
  img->SetSpacing(grid.Spacing);
  img->SetDirection(m_FixedImage->GetDirection());
  img->Allocate();
  m_Compositor->Composite(
    BlockTransforms(), img->GetBufferPointer(), nullptr, VertebraCompositingFilter::RowRangeFunctionType(), m_Threader);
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
  spinereg::CentralDifferenceDerivative(
    ParametersType(m_Parameterization->GetParameters()),
    [this](const ParametersType & p) { m_Parameterization->SetParameters(p); },
    [this] { return GetValue(); },
    [this](NumberOfParametersType) { return m_FiniteDifferenceStep; },
    derivative);
  value = GetValue();
}

LightObject::Pointer
GroupwiseLC2Metric::InternalClone() const
{
  Pointer c = Self::New();
  spinereg::CopyLC2Settings(*this, *c);
  c->m_LabelImage = m_LabelImage;
  c->m_Parameterization = m_Parameterization ? m_Parameterization->DeepCopy() : nullptr;
  c->m_PatchRegionMarginMM = m_PatchRegionMarginMM;
  c->m_BoxMarginMM = m_BoxMarginMM;
  c->m_TissueShellMM = m_TissueShellMM;
  c->m_FillValue = m_FillValue;
  c->m_AutomaticFillValue = m_AutomaticFillValue;
  c->m_BackgroundTransform = m_BackgroundTransform;
  c->m_VaryingBlock = m_VaryingBlock;
  if (m_Initialized)
  {
    c->m_Evaluation.CopyPreparedState(m_Evaluation);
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
  spinereg::PrintLC2Settings(*this, os, indent);
  os << indent << "LabelImage: " << m_LabelImage.GetPointer() << std::endl;
  os << indent << "BoxMarginMM: " << m_BoxMarginMM << std::endl;
  os << indent << "PatchRegionMarginMM: " << m_PatchRegionMarginMM << std::endl;
}
} // namespace itk
