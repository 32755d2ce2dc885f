/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkSpineRegVertebraPerturbation.h"

#include "itkMultiThreaderBase.h"
#include "itkSpineRegLabelUtilities.h"
#include "itkSpineRegRigidPose.h"
#include "itkVertebraCompositingFilter.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace itk
{
namespace spinereg
{
PerturbedSpineCT
PerturbVertebraeOnCTGrid(const CTImageType *             ct,
                         const LabelImageType *          labels,
                         VertebraRigidParameterization * perturbations,
                         unsigned int                    threads)
{
  if (!ct || !labels)
  {
    itkGenericExceptionMacro(<< "PerturbVertebraeOnCTGrid: the CT and its label map are required");
  }
  if (!perturbations || perturbations->GetNumberOfBlocks() == 0)
  {
    itkGenericExceptionMacro(<< "PerturbVertebraeOnCTGrid: no perturbation blocks");
  }
  CheckLabelMapMatches(ct, labels);

  // HU: the compositing filter on the CT grid, the soft tissue at the identity.
  auto identity = RigidTransformType::New();
  auto f = VertebraCompositingFilter::New();
  f->SetCT(ct);
  f->SetLabelImage(labels);
  f->SetParameterization(perturbations);
  f->SetOutputGridFromImage(ct);
  f->SetBackgroundTransform(identity);
  // The places the vertebrae leave get the fill value, as before the
  // background inpainting existed (the thesis protocol's perturbed CT).
  f->SetInpaintBackground(false);
  if (threads > 0)
  {
    f->GetMultiThreader()->SetMaximumNumberOfThreads(threads);
    f->GetMultiThreader()->SetNumberOfWorkUnits(threads);
  }
  f->Update(); // throws on a block label absent from the map
  PerturbedSpineCT out;
  out.CT = f->GetOutput();
  out.CT->DisconnectPipeline();

  // Labels: nearest neighbour, block by block (the lower block wins a shared voxel).
  out.Labels = LabelImageType::New();
  out.Labels->CopyInformation(labels);
  out.Labels->SetRegions(labels->GetLargestPossibleRegion());
  out.Labels->Allocate();
  out.Labels->FillBuffer(0);
  const auto             size = labels->GetLargestPossibleRegion().GetSize();
  const long             n[3] = { static_cast<long>(size[0]), static_cast<long>(size[1]), static_cast<long>(size[2]) };
  const LabelPixelType * in = labels->GetBufferPointer();
  LabelPixelType *       dst = out.Labels->GetBufferPointer();
  const auto             infos = ComputeLabelInfo(labels);
  MultiThreaderBase::Pointer threader = MultiThreaderBase::New();
  if (threads > 0)
  {
    threader->SetMaximumNumberOfThreads(threads);
    threader->SetNumberOfWorkUnits(threads);
  }
  for (unsigned b = 0; b < perturbations->GetNumberOfBlocks(); ++b)
  {
    const int  label = perturbations->GetLabel(b);
    const auto info = std::find_if(infos.begin(), infos.end(), [&](const LabelInfo & i) { return i.Label == label; });
    if (info == infos.end())
    {
      itkGenericExceptionMacro(<< "PerturbVertebraeOnCTGrid: label " << label << " is not in the label map");
    }
    const RigidTransformType * p = perturbations->GetTransform(b);
    // Output index -> CT continuous index: c0 + M i.
    auto mapIndex = [&](double i0, double i1, double i2) {
      ContinuousIndex<double, 3> ci;
      ci[0] = i0;
      ci[1] = i1;
      ci[2] = i2;
      Point<double, 3> q;
      labels->TransformContinuousIndexToPhysicalPoint(ci, q);
      return labels->TransformPhysicalPointToContinuousIndex<double, double>(p->TransformPoint(q));
    };
    const auto c0 = mapIndex(0, 0, 0);
    double     M[9];
    for (int k = 0; k < 3; ++k)
    {
      const auto ck = mapIndex(k == 0, k == 1, k == 2);
      for (int d = 0; d < 3; ++d)
      {
        M[3 * d + k] = ck[d] - c0[d];
      }
    }
    // The output box: the vertebra's label box (voxel edges) mapped by P^-1.
    auto inverse = InvertRigid(p);
    long lo[3], hi[3];
    for (int d = 0; d < 3; ++d)
    {
      lo[d] = std::numeric_limits<long>::max();
      hi[d] = std::numeric_limits<long>::min();
    }
    for (const auto & corner : info->Corners) // the label's box, its outer faces (ComputeLabelInfo)
    {
      const auto oi = labels->TransformPhysicalPointToContinuousIndex<double, double>(inverse->TransformPoint(corner));
      for (int d = 0; d < 3; ++d)
      {
        lo[d] = std::min(lo[d], static_cast<long>(std::floor(oi[d])) - 1);
        hi[d] = std::max(hi[d], static_cast<long>(std::ceil(oi[d])) + 1);
      }
    }
    for (int d = 0; d < 3; ++d)
    {
      lo[d] = std::max(lo[d], 0L);
      hi[d] = std::min(hi[d], n[d] - 1);
    }
    if (lo[0] > hi[0] || lo[1] > hi[1] || lo[2] > hi[2])
    {
      continue; // moved out of the grid
    }
    const auto value = static_cast<LabelPixelType>(label);
    threader->ParallelizeArray(
      lo[2],
      hi[2] + 1,
      [&](SizeValueType k) {
        for (long j = lo[1]; j <= hi[1]; ++j)
        {
          for (long i = lo[0]; i <= hi[0]; ++i)
          {
            long src[3];
            for (int d = 0; d < 3; ++d)
            {
              src[d] = std::lround(c0[d] + M[3 * d] * i + M[3 * d + 1] * j + M[3 * d + 2] * double(k));
            }
            if (src[0] < 0 || src[1] < 0 || src[2] < 0 || src[0] >= n[0] || src[1] >= n[1] || src[2] >= n[2])
            {
              continue;
            }
            const size_t o = static_cast<size_t>(i + n[0] * (j + n[1] * static_cast<long>(k)));
            if (dst[o] == 0 && in[src[0] + n[0] * (src[1] + n[1] * src[2])] == value)
            {
              dst[o] = value;
            }
          }
        }
      },
      nullptr);
  }
  return out;
}

RigidTransformType::Pointer
PerturbedVertebraPose(const RigidTransformType * pose, const RigidTransformType * perturbation)
{
  if (!pose || !perturbation)
  {
    itkGenericExceptionMacro(<< "PerturbedVertebraPose: null transform");
  }
  return ComposeRigid(InvertRigid(perturbation), pose);
}
} // namespace spinereg
} // namespace itk
