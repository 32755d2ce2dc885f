/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
// The random-start protocol shared by the evaluate modes and the demo: the
// protocol options, the case, the perturbed starts and the vertebrae's TREs.
#include "spineregArguments.h"
#include "spineregEvaluate.h"

#include "itkSpineRegIO.h"
#include "itkSpineRegRigidPose.h"

#include <nlohmann/json.hpp>

#include <cmath>
#include <fstream>
#include <iostream>

namespace spinereg
{
using namespace itk::spinereg;

double
Mean(const std::vector<double> & v)
{
  double s = 0;
  for (double x : v)
  {
    s += x;
  }
  return v.empty() ? 0.0 : s / v.size();
}

double
StandardDeviation(const std::vector<double> & v)
{
  const double m = Mean(v);
  double       s = 0;
  for (double x : v)
  {
    s += (x - m) * (x - m);
  }
  return v.size() < 2 ? 0.0 : std::sqrt(s / (v.size() - 1));
}

itk::Vector<double, 3>
ReadCaseBeamDirection(const std::string & dir)
{
  itk::Vector<double, 3> beam;
  std::ifstream          in(dir + "/us.json");
  nlohmann::json         j;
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

EvaluationProtocol
ParseEvaluationProtocol(const Arguments & a)
{
  EvaluationProtocol p;
  p.Trials = a.GetInt("trials", p.Trials);
  if (p.Trials < 1 || p.Trials > 100000)
  {
    throw UsageError("--trials must be in [1, 100000]");
  }
  p.Seed = a.GetInt("seed", p.Seed);
  if (p.Seed < 0)
  {
    throw UsageError("--seed must be >= 0");
  }
  p.RangeMM = a.GetDouble("range-mm", p.RangeMM);
  p.RangeDeg = a.GetDouble("range-deg", p.RangeDeg);
  if (!(p.RangeMM >= 0) || !(p.RangeDeg >= 0)) // NaN too
  {
    throw UsageError("--range-mm and --range-deg must be >= 0");
  }
  return p;
}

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

std::vector<double>
VertebraTREs(const EvaluationCase & c, const RigidTransformType * estimate, const std::vector<int> & levels)
{
  std::vector<double> out;
  for (const auto & info : c.Info)
  {
    if (!levels.empty() && std::find(levels.begin(), levels.end(), info.Label) == levels.end())
    {
      continue;
    }
    const auto    it = c.Truth.Vertebrae.find(info.Label);
    const auto *  truth = it != c.Truth.Vertebrae.end() ? it->second.GetPointer() : c.Truth.Global.GetPointer();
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

RigidTransformType::Pointer
PerturbedStart(const RigidTransformType *    truth,
               const itk::Point<double, 3> & worldCentre,
               double                        rangeMM,
               double                        rangeDeg,
               std::mt19937 &                rng)
{
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const double                           r = rangeDeg * M_PI / 180.0;
  const double                           ax = u(rng) * r, ay = u(rng) * r, az = u(rng) * r;
  const double                           tx = u(rng) * rangeMM, ty = u(rng) * rangeMM, tz = u(rng) * rangeMM;
  auto                                   offset = MakeRigidTransform(worldCentre, ax, ay, az, tx, ty, tz);
  // init(p) = truth(offset(p)): the start is the truth seen through a displaced world.
  auto start = ComposeRigid(truth, offset);
  return start;
}

void
WriteEvaluationResults(const Arguments & a, const std::string & markdown, const std::string & json)
{
  std::cout << markdown;
  if (a.Has("out"))
  {
    WriteTextFileAtomic(a.Get("out"), markdown);
  }
  if (a.Has("json"))
  {
    WriteTextFileAtomic(a.Get("json"), json);
  }
}
} // namespace spinereg
