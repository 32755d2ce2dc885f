/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkSpineRegEvaluationStatistics.h"

#include "itkMacro.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace itk
{
namespace spinereg
{
double
Mean(const std::vector<double> & values)
{
  double s = 0;
  for (double x : values)
  {
    s += x;
  }
  return values.empty() ? 0.0 : s / values.size();
}

double
StandardDeviation(const std::vector<double> & values)
{
  const double m = Mean(values);
  double       s = 0;
  for (double x : values)
  {
    s += (x - m) * (x - m);
  }
  return values.size() < 2 ? 0.0 : std::sqrt(s / (values.size() - 1));
}

double
Median(std::vector<double> values)
{
  std::sort(values.begin(), values.end());
  const size_t n = values.size();
  return n == 0 ? 0.0 : (n % 2 ? values[n / 2] : 0.5 * (values[n / 2 - 1] + values[n / 2]));
}

std::size_t
CountBelow(const std::vector<double> & values, double bound)
{
  return static_cast<std::size_t>(std::count_if(values.begin(), values.end(), [bound](double x) { return x < bound; }));
}

bool
AllBelow(const std::vector<double> & values, double bound)
{
  return CountBelow(values, bound) == values.size();
}

namespace
{
void
checkSameLength(const std::vector<double> & initialTRE, const std::vector<bool> & success, const char * what)
{
  if (initialTRE.size() != success.size())
  {
    itkGenericExceptionMacro(<< what << ": " << initialTRE.size() << " initial TREs but " << success.size()
                             << " success flags");
  }
}
} // namespace

std::vector<CaptureRangeBin>
SuccessByInitialTRE(const std::vector<double> & initialTRE,
                    const std::vector<bool> &   success,
                    double                      width,
                    unsigned                    bins)
{
  checkSameLength(initialTRE, success, "SuccessByInitialTRE");
  if (!(width > 0.0) || bins == 0)
  {
    itkGenericExceptionMacro(<< "SuccessByInitialTRE: the bin width must be > 0 and there must be a bin");
  }
  std::vector<CaptureRangeBin> out(bins);
  for (unsigned b = 0; b < bins; ++b)
  {
    out[b].Lower = width * b;
    out[b].Upper = b + 1 == bins ? std::numeric_limits<double>::infinity() : width * (b + 1);
    for (size_t t = 0; t < initialTRE.size(); ++t)
    {
      if (initialTRE[t] >= out[b].Lower && initialTRE[t] < out[b].Upper)
      {
        ++out[b].Trials;
        out[b].Successes += success[t] ? 1 : 0;
      }
    }
  }
  return out;
}

double
LargestSuccessfulInitialTRE(const std::vector<double> & initialTRE, const std::vector<bool> & success)
{
  checkSameLength(initialTRE, success, "LargestSuccessfulInitialTRE");
  double largest = 0.0;
  for (size_t t = 0; t < initialTRE.size(); ++t)
  {
    if (success[t])
    {
      largest = std::max(largest, initialTRE[t]);
    }
  }
  return largest;
}

} // namespace spinereg
} // namespace itk
