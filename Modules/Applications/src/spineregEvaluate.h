/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef spineregEvaluate_h
#define spineregEvaluate_h

#include "itkSpineRegEvaluationCase.h"
#include "itkSpineRegEvaluationStatistics.h"
#include "itkSpineRegRandomStarts.h"

#include <string>

namespace spinereg
{
class Arguments;

// The protocol, the case, its TREs and the tables' statistics are the
// Evaluation module's (itkSpineRegRandomStarts.h, itkSpineRegEvaluationCase.h,
// itkSpineRegEvaluationStatistics.h); the commands parse and print them.
using itk::spinereg::EvaluationCase;
using itk::spinereg::EvaluationProtocol;

/** The random-start protocol options every `evaluate` mode takes: --trials
 * (in [1, 100000], default 10), --seed (>= 0, default 1), --range-mm and
 * --range-deg (the uniform start range per parameter, >= 0, default 10).
 * Throws UsageError on a bad value. */
EvaluationProtocol
ParseEvaluationProtocol(const Arguments & a);

/** An evaluation's results: the Markdown table on stdout and in --out,
 * the JSON text in --json (when given). */
void
WriteEvaluationResults(const Arguments & a, const std::string & markdown, const std::string & json);

/** `spinereg evaluate xray|us|gaussian --data DIR`: the random-start
 * protocol of `mode` (its table on stdout, --out, --json). */
int
RunEvaluateRigid(const Arguments & a, const std::string & mode);
} // namespace spinereg

#endif
