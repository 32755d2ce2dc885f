/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkSpineRegEvaluationCase.h"

#include "itkImageRegionConstIteratorWithIndex.h"
#include "itkSpineRegIO.h"
#include "itkSpineRegRigidPose.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <fstream>

namespace itk
{
namespace spinereg
{
namespace
{
bool
inLevels(const std::vector<int> & levels, int label)
{
  return levels.empty() || std::find(levels.begin(), levels.end(), label) != levels.end();
}
} // namespace

EvaluationCase
LoadEvaluationCase(const std::string & dir)
{
  EvaluationCase c;
  c.CT = ReadImage<CTImageType>(dir + "/ct.nii.gz", "CT");
  c.Labels = ReadImage<LabelImageType>(dir + "/labels.nii.gz", "label map");
  CheckLabelMapMatches(c.CT, c.Labels);
  c.Truth = ReadCaseTruthDirectory(dir);
  c.Info = ComputeLabelInfo(c.Labels);
  if (c.Info.empty())
  {
    itkGenericExceptionMacro(<< "the label map of \"" << dir << "\" has no vertebra");
  }
  return c;
}

void
KeepScoredLevelsLabelled(LabelImageType * labels, const CaseTruth & truth)
{
  if (truth.ScoredLabels.empty() || !labels)
  {
    return;
  }
  const auto [lo, hi] = std::minmax_element(truth.ScoredLabels.begin(), truth.ScoredLabels.end());
  auto * l = labels->GetBufferPointer();
  for (size_t v = 0; v < labels->GetBufferedRegion().GetNumberOfPixels(); ++v)
  {
    l[v] = (l[v] >= *lo && l[v] <= *hi) ? l[v] : 0;
  }
}

Vector<double, 3>
ReadCaseBeamDirection(const std::string & dir)
{
  Vector<double, 3> beam;
  std::ifstream     in(dir + "/us.json");
  nlohmann::json    j;
  try
  {
    in >> j;
    for (unsigned k = 0; k < 3; ++k)
    {
      beam[k] = j.at("beam_direction").at(k).get<double>();
    }
  }
  catch (const std::exception & e)
  {
    itkGenericExceptionMacro(<< "cannot read the beam direction from \"" << dir << "/us.json\": " << e.what());
  }
  return beam;
}

const RigidTransformType *
TruePose(const EvaluationCase & c, int label)
{
  const auto   it = c.Truth.Vertebrae.find(label);
  const auto * pose = it != c.Truth.Vertebrae.end() ? it->second.GetPointer() : c.Truth.Global.GetPointer();
  if (!pose)
  {
    itkGenericExceptionMacro(<< "TruePose: the case has no true pose");
  }
  return pose;
}

Point<double, 3>
RegionCentre(const EvaluationCase & c, const std::vector<int> & levels)
{
  Point<double, 3> centre;
  centre.Fill(0.0);
  double n = 0;
  for (const auto & info : c.Info)
  {
    if (inLevels(levels, info.Label))
    {
      for (unsigned d = 0; d < 3; ++d)
      {
        centre[d] += info.Centroid[d];
      }
      n += 1;
    }
  }
  if (n == 0)
  {
    itkGenericExceptionMacro(<< "RegionCentre: no vertebra of the case is among the " << levels.size()
                             << " levels asked");
  }
  for (unsigned d = 0; d < 3; ++d)
  {
    centre[d] /= n;
  }
  return centre;
}

std::vector<double>
VertebraTREs(const EvaluationCase & c, const RigidTransformType * estimate, const std::vector<int> & levels)
{
  std::vector<double> out;
  for (const auto & info : c.Info)
  {
    if (!inLevels(levels, info.Label))
    {
      continue;
    }
    const auto *  truth = TruePose(c, info.Label);
    auto          inverse = InvertRigid(truth);
    PointListType world;
    for (const auto & corner : info.Corners)
    {
      world.push_back(inverse->TransformPoint(corner));
    }
    out.push_back(ComputeTargetRegistrationError(estimate, truth, world));
  }
  return out;
}

std::vector<Point<double, 3>>
LabelVoxelPoints(const LabelImageType * labels, int label, unsigned int stride)
{
  if (!labels)
  {
    itkGenericExceptionMacro(<< "LabelVoxelPoints: null label map");
  }
  stride = std::max(1u, stride);
  std::vector<Point<double, 3>>                     points;
  ImageRegionConstIteratorWithIndex<LabelImageType> it(labels, labels->GetBufferedRegion());
  size_t                                            k = 0;
  for (; !it.IsAtEnd(); ++it)
  {
    if (static_cast<int>(it.Get()) != label)
    {
      continue;
    }
    if (k++ % stride == 0)
    {
      Point<double, 3> p;
      labels->TransformIndexToPhysicalPoint(it.GetIndex(), p);
      points.push_back(p);
    }
  }
  if (points.empty())
  {
    itkGenericExceptionMacro(<< "LabelVoxelPoints: label " << label << " has no voxel");
  }
  return points;
}

std::vector<Point<double, 3>>
VertebraVoxelSample(const EvaluationCase & c, int label)
{
  auto voxels = LabelVoxelPoints(c.Labels, label, 1);
  if (voxels.size() > 20000)
  {
    voxels = LabelVoxelPoints(c.Labels, label, static_cast<unsigned>(voxels.size() / 20000 + 1));
  }
  return voxels;
}

double
MeanTargetRegistrationError(const RigidTransformType *            estimate,
                            const RigidTransformType *            truth,
                            const std::vector<Point<double, 3>> & ctPoints)
{
  if (!estimate || !truth || ctPoints.empty())
  {
    itkGenericExceptionMacro(<< "MeanTargetRegistrationError: null transform or no point");
  }
  const auto inverse = InvertRigid(truth);
  double     sum = 0.0;
  for (const auto & p : ctPoints)
  {
    sum += (estimate->TransformPoint(inverse->TransformPoint(p)) - p).GetNorm();
  }
  return sum / static_cast<double>(ctPoints.size());
}

} // namespace spinereg
} // namespace itk
