/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkLC2Evaluation.h"
#include "itkSpineRegIO.h"
#include "itkSpineRegLabelUtilities.h"

#include <algorithm>

namespace itk
{
namespace spinereg
{
void
LC2Evaluation::SetUltrasound(const UltrasoundImageType *     us,
                             const UltrasoundMaskImageType * mask,
                             const UltrasoundProbeGeometry & probe,
                             unsigned int                    shrink,
                             const std::string &             what)
{
  CheckImageIsUsable(us, "ultrasound volume");
  probe.Validate();
  if (us->GetBufferedRegion() != us->GetLargestPossibleRegion())
  {
    itkGenericExceptionMacro(<< what << ": the ultrasound volume must be fully buffered");
  }
  if (mask)
  {
    CheckLabelMapMatches(us, mask);
  }
  m_Grid = MakeLC2EvaluationGrid(us, mask, shrink, what);
}

void
LC2Evaluation::PrepareKernel(const CTImageType *                    ct,
                             const ImageBase<3>::DirectionType &    direction,
                             const UltrasoundProbeGeometry &        probe,
                             const UltrasoundSimulationParameters & parameters,
                             unsigned int                           shrink,
                             MultiThreaderBase *                    threader)
{
  m_Kernel = UltrasoundSimulationKernel();
  m_Kernel.SetCT(ct);
  m_Kernel.SetGrid(m_Grid.Size, m_Grid.Origin, m_Grid.Spacing, direction);
  m_Kernel.SetProbe(probe);
  // Central differences of a step edge fall by s on a grid s times coarser.
  auto p = parameters;
  p.BoneGradientThreshold /= shrink;
  m_Kernel.SetParameters(p);
  m_Kernel.SetMask(&m_Grid.Mask);
  m_Kernel.SetMultiThreader(threader);
  m_Kernel.Prepare();
}

void
LC2Evaluation::ComputeFieldOfViewTotals()
{
  m_Kernel.ComputeFieldOfViewTotals(m_Grid.U.data(), m_FieldOfViewN, m_FieldOfViewSU, m_FieldOfViewSUU);
}

void
LC2Evaluation::GetGridSize(long n[3]) const
{
  for (unsigned d = 0; d < 3; ++d)
  {
    n[d] = static_cast<long>(m_Grid.Size[d]);
  }
}

void
LC2Evaluation::PrepareIntensityGradientPatches(unsigned int                                radius,
                                               unsigned int                                stride,
                                               IntensityGradientPatchLC2::GradientFeatures features,
                                               const UltrasoundProbeGeometry &             probe,
                                               double                                      echoDepth)
{
  long n[3];
  GetGridSize(n);
  m_IntensityGradientPatches = IntensityGradientPatchLC2();
  m_IntensityGradientPatches.Prepare(
    n, m_Kernel.GetGradientMatrix(), m_Grid.U, m_Kernel.GetFieldOfViewMask(), radius, stride);
  const auto   d = probe.GetCentralBeamDirection();
  const double beam[3] = { d[0], d[1], d[2] };
  m_IntensityGradientPatches.SetGradientFeatures(features, beam, echoDepth);
}

void
LC2Evaluation::CopyPreparedState(const LC2Evaluation & other)
{
  m_Grid = other.m_Grid;
  m_FieldOfViewN = other.m_FieldOfViewN;
  m_FieldOfViewSU = other.m_FieldOfViewSU;
  m_FieldOfViewSUU = other.m_FieldOfViewSUU;
  m_IntensityGradientPatches = other.m_IntensityGradientPatches;
}

double
LC2Evaluation::GetMinimumOverlap(double fraction) const
{
  return std::max(1.0, fraction * m_Kernel.GetNumberOfMaskVoxels());
}

double
LC2Evaluation::GetBoneValue(const LC2Moments & m, bool fitBoneInterfaceValue) const
{
  if (fitBoneInterfaceValue && m.BoneN > 0.0)
  {
    return m.BoneSU / m.BoneN;
  }
  return m_Grid.UMax;
}

LC2Evaluation::SimulationBuffers
LC2Evaluation::GetSimulationBuffers(bool usePatchLC2) const
{
  SimulationBuffers b;
  if (usePatchLC2)
  {
    const SizeValueType nv = m_Kernel.GetNumberOfVoxels();
    m_BufR.resize(nv);
    m_BufP.resize(nv);
    m_BufLabel.resize(nv);
    b.R = m_BufR.data();
    b.P = m_BufP.data();
    b.Labels = m_BufLabel.data();
  }
  return b;
}

LC2Result
LC2Evaluation::Fit(LC2Moments & mom, const FitOptions & o, MultiThreaderBase * threader, bool & noOverlap) const
{
  noOverlap = false;
  if (mom.GetTotalCount() < GetMinimumOverlap(o.MinimumOverlapFraction))
  {
    noOverlap = true;
    return LC2Result();
  }
  if (o.ScoreWholeFieldOfView)
  {
    SetFieldOfViewTotals(mom);
  }
  const double bone = GetBoneValue(mom, o.FitBoneInterfaceValue);
  LC2Result    result = ComputeLC2FromMoments(mom, bone);
  if (!result.Valid)
  {
    noOverlap = true;
    return result;
  }
  if (o.UsePatchLC2)
  {
    long n[3];
    GetGridSize(n);
    const double patchBone = o.PatchUsesFittedBoneValue ? bone : m_Grid.UMax;
    result.LC2 = ComputePatchLC2(m_Grid.U.data(),
                                 m_BufP.data(),
                                 m_BufR.data(),
                                 m_BufLabel.data(),
                                 n,
                                 static_cast<float>(o.MappedCTOffset),
                                 static_cast<float>(m_Grid.UMean),
                                 o.PatchRadius,
                                 o.PatchStride,
                                 patchBone - m_Grid.UMean,
                                 threader,
                                 m_Channels);
  }
  return result;
}

LC2Result
LC2Evaluation::FitIntensityGradientPatches(const float *       hu,
                                           double              covered,
                                           double              minimumOverlapFraction,
                                           MultiThreaderBase * threader,
                                           bool &              noOverlap,
                                           const long *        changed) const
{
  LC2Result result;
  noOverlap = covered < GetMinimumOverlap(minimumOverlapFraction);
  if (noOverlap)
  {
    return result;
  }
  result.LC2 = changed ? m_IntensityGradientPatches.EvaluateChange(hu, changed, threader)
                       : m_IntensityGradientPatches.Evaluate(hu, threader);
  result.NumberOfVoxels = covered;
  result.Valid = true;
  return result;
}
} // namespace spinereg
} // namespace itk
