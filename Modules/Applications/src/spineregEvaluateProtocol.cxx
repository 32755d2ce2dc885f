/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
// The evaluate modes' command-line side of the random-start protocol: its
// options, and where the results go.
#include "spineregArguments.h"
#include "spineregEvaluate.h"

#include "itkSpineRegIO.h"

#include <iostream>

namespace spinereg
{
using itk::spinereg::WriteTextFileAtomic;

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
