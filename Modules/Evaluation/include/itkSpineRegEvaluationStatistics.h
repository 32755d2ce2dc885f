/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkSpineRegEvaluationStatistics_h
#define itkSpineRegEvaluationStatistics_h

#include "SpineRegEvaluationExport.h"

#include <cstddef>
#include <vector>

namespace itk
{
namespace spinereg
{
/** The summary statistics of the evaluation tables. Mean: 0 for no value;
 * StandardDeviation: the sample standard deviation (n - 1), 0 below two
 * values; Median: the middle value, the mean of the two middle ones for an
 * even count, 0 for no value. */
SpineRegEvaluation_EXPORT double
Mean(const std::vector<double> & values);
SpineRegEvaluation_EXPORT double
StandardDeviation(const std::vector<double> & values);
SpineRegEvaluation_EXPORT double
Median(std::vector<double> values);

/** Success counting: how many values are below `bound` (NaN is not), and
 * whether every one is (true for none). */
SpineRegEvaluation_EXPORT std::size_t
                          CountBelow(const std::vector<double> & values, double bound);
SpineRegEvaluation_EXPORT bool
AllBelow(const std::vector<double> & values, double bound);

/** How often the trials starting in [Lower, Upper) mm of initial TRE succeeded. */
struct CaptureRangeBin
{
  double      Lower{ 0.0 };
  double      Upper{ 0.0 }; // +infinity for the last bin
  std::size_t Trials{ 0 };
  std::size_t Successes{ 0 };
};

/** The capture-range table: `bins` bins of `width` mm from 0, the last one
 * open-ended. initialTRE and success are per trial, of equal length (an
 * ExceptionObject otherwise). */
SpineRegEvaluation_EXPORT std::vector<CaptureRangeBin>
                          SuccessByInitialTRE(const std::vector<double> & initialTRE,
                                              const std::vector<bool> &   success,
                                              double                      width = 5.0,
                                              unsigned                    bins = 5);

/** The capture range: the largest initial TRE of a successful trial (0 when
 * none succeeded); same lengths as SuccessByInitialTRE. */
SpineRegEvaluation_EXPORT double
LargestSuccessfulInitialTRE(const std::vector<double> & initialTRE, const std::vector<bool> & success);

} // namespace spinereg
} // namespace itk

#endif
