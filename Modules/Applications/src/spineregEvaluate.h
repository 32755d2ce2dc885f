/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef spineregEvaluate_h
#define spineregEvaluate_h

#include "itkSpineRegCaseTruth.h"
#include "itkSpineRegLabelUtilities.h"
#include "itkSpineRegTypes.h"
#include "itkVector.h"

#include <random>
#include <string>
#include <vector>

namespace spinereg
{
class Arguments;

/** The random-start protocol options every `evaluate` mode takes: --trials
 * (in [1, 100000], default 10), --seed (>= 0, default 1), --range-mm and
 * --range-deg (the uniform start range per parameter, >= 0, default 10).
 * Throws UsageError on a bad value. */
struct EvaluationProtocol
{
  long   Trials{ 10 };
  long   Seed{ 1 };
  double RangeMM{ 10.0 };
  double RangeDeg{ 10.0 };
};
EvaluationProtocol
ParseEvaluationProtocol(const Arguments & a);

/** A phantom case as the evaluation protocols use it. */
struct EvaluationCase
{
  itk::spinereg::CTImageType::Pointer    CT;
  itk::spinereg::LabelImageType::Pointer Labels;
  itk::spinereg::CaseTruth               Truth;
  std::vector<itk::spinereg::LabelInfo>  Info;
};

EvaluationCase
LoadEvaluationCase(const std::string & dir);

/** TRE (mm) of each vertebra in `levels` (all when empty): RMS over the 8
 * corners of its bounding box, mapped to the world by its true pose. */
std::vector<double>
VertebraTREs(const EvaluationCase &                    c,
             const itk::spinereg::RigidTransformType * estimate,
             const std::vector<int> &                  levels);

/** truth o offset, the offset uniform in +-rangeMM / +-rangeDeg per component about worldCentre. */
itk::spinereg::RigidTransformType::Pointer
PerturbedStart(const itk::spinereg::RigidTransformType * truth,
               const itk::Point<double, 3> &             worldCentre,
               double                                    rangeMM,
               double                                    rangeDeg,
               std::mt19937 &                            rng);
/** Mean of v (0 when empty) and its sample standard deviation (0 below 2 values). */
double
Mean(const std::vector<double> & v);
double
StandardDeviation(const std::vector<double> & v);

/** The linear probe's beam direction of a case directory (DIR/us.json's
 * "beam_direction"); throws an ExceptionObject naming the file if it is
 * missing or malformed. */
itk::Vector<double, 3>
ReadCaseBeamDirection(const std::string & dir);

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
