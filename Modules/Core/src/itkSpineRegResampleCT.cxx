/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkSpineRegResampleCT.h"

#include "itkLinearInterpolateImageFunction.h"
#include "itkNearestNeighborInterpolateImageFunction.h"
#include "itkResampleImageFilter.h"
#include "itkSpineRegLabelUtilities.h"

#include <algorithm>
#include <cmath>

namespace itk
{
namespace spinereg
{
bool
ResampleCoarseCT(const CTImageType *       ct,
                 const LabelImageType *    labels,
                 int                       level,
                 double                    maxSpacing,
                 unsigned                  margin,
                 unsigned                  threads,
                 CTImageType::Pointer &    fineCT,
                 LabelImageType::Pointer & fineLabels)
{
  fineCT = nullptr;
  fineLabels = nullptr;
  if (!ct)
  {
    itkGenericExceptionMacro(<< "ResampleCoarseCT: no CT given");
  }
  if (!std::isfinite(maxSpacing) || maxSpacing < 0.0)
  {
    itkGenericExceptionMacro(<< "the largest CT spacing must be finite and >= 0 mm (0: the CT's own grid), got "
                             << maxSpacing);
  }
  if (labels)
  {
    CheckLabelMapMatches(ct, labels);
  }
  const auto & sp = ct->GetSpacing();
  if (maxSpacing == 0.0 || (sp[0] <= maxSpacing && sp[1] <= maxSpacing && sp[2] <= maxSpacing))
  {
    return false;
  }
  const auto region = ct->GetLargestPossibleRegion();
  Index<3>   lo = region.GetIndex(), hi = region.GetUpperIndex();
  if (labels)
  {
    bool any = false;
    if (level != 0)
    {
      GetLabelInfo(labels, level); // throws for an absent label
    }
    for (const auto & info : ComputeLabelInfo(labels))
    {
      if (level != 0 && info.Label != level)
      {
        continue;
      }
      for (unsigned d = 0; d < 3; ++d)
      {
        lo[d] = any ? std::min(lo[d], info.LowerIndex[d]) : info.LowerIndex[d];
        hi[d] = any ? std::max(hi[d], info.UpperIndex[d]) : info.UpperIndex[d];
      }
      any = true;
    }
    for (unsigned d = 0; d < 3; ++d)
    {
      lo[d] = std::max<IndexValueType>(region.GetIndex(d), lo[d] - static_cast<IndexValueType>(margin));
      hi[d] = std::min<IndexValueType>(region.GetUpperIndex()[d], hi[d] + static_cast<IndexValueType>(margin));
    }
  }
  CTImageType::SpacingType   fine;
  CTImageType::SizeType      size;
  ContinuousIndex<double, 3> first;
  for (unsigned d = 0; d < 3; ++d)
  {
    fine[d] = std::min(sp[d], maxSpacing);
    const double extent = (hi[d] - lo[d] + 1) * sp[d];
    size[d] = std::max<SizeValueType>(1, static_cast<SizeValueType>(std::floor(extent / fine[d] + 1e-6)));
    // The first fine voxel's centre, in the CT's continuous index: the box's
    // lower edge plus half a fine voxel, the fine voxels centred in the box.
    first[d] = lo[d] - 0.5 + (0.5 * (extent - size[d] * fine[d]) + 0.5 * fine[d]) / sp[d];
  }
  Point<double, 3> origin;
  ct->TransformContinuousIndexToPhysicalPoint(first, origin);
  auto resampleCT = ResampleImageFilter<CTImageType, CTImageType>::New();
  resampleCT->SetInput(ct);
  resampleCT->SetInterpolator(LinearInterpolateImageFunction<CTImageType, double>::New());
  resampleCT->SetOutputOrigin(origin);
  resampleCT->SetOutputSpacing(fine);
  resampleCT->SetOutputDirection(ct->GetDirection());
  resampleCT->SetSize(size);
  resampleCT->SetDefaultPixelValue(-1000.0f);
  if (threads > 0)
  {
    resampleCT->SetNumberOfWorkUnits(threads);
  }
  resampleCT->Update();
  fineCT = resampleCT->GetOutput();
  fineCT->DisconnectPipeline();
  if (labels)
  {
    auto resampleLabels = ResampleImageFilter<LabelImageType, LabelImageType>::New();
    resampleLabels->SetInput(labels);
    resampleLabels->SetInterpolator(NearestNeighborInterpolateImageFunction<LabelImageType, double>::New());
    resampleLabels->SetReferenceImage(fineCT);
    resampleLabels->UseReferenceImageOn();
    resampleLabels->SetDefaultPixelValue(0);
    if (threads > 0)
    {
      resampleLabels->SetNumberOfWorkUnits(threads);
    }
    resampleLabels->Update();
    fineLabels = resampleLabels->GetOutput();
    fineLabels->DisconnectPipeline();
  }
  return true;
}
} // namespace spinereg
} // namespace itk
