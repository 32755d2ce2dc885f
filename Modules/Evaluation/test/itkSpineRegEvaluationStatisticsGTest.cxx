/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkSpineRegEvaluationStatistics.h"

#include "itkMacro.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

using namespace itk::spinereg;

TEST(EvaluationStatistics, MeanStandardDeviationMedian)
{
  // 2, 4, 4, 4, 5, 5, 7, 9: mean 5, sum of squares 32, sample variance 32 / 7.
  const std::vector<double> v{ 9, 4, 2, 5, 4, 7, 4, 5 };
  EXPECT_DOUBLE_EQ(Mean(v), 5.0);
  EXPECT_DOUBLE_EQ(StandardDeviation(v), std::sqrt(32.0 / 7.0));
  EXPECT_DOUBLE_EQ(Median(v), 4.5); // even count: the mean of 4 and 5
  EXPECT_DOUBLE_EQ(Median({ 3.0, -1.0, 10.0 }), 3.0);
  EXPECT_DOUBLE_EQ(Median({ 7.0 }), 7.0);
  // The empty and one-value conventions the tables rely on.
  EXPECT_EQ(Mean({}), 0.0);
  EXPECT_EQ(Median({}), 0.0);
  EXPECT_EQ(StandardDeviation({}), 0.0);
  EXPECT_EQ(StandardDeviation({ 3.0 }), 0.0);
}

TEST(EvaluationStatistics, SuccessCounting)
{
  // Final TREs of six trials against a 2 mm bound: 2.0 itself is a failure, NaN too.
  const std::vector<double> tre{ 0.5, 1.99, 2.0, 7.5, std::numeric_limits<double>::quiet_NaN(), 1.0 };
  EXPECT_EQ(CountBelow(tre, 2.0), 3u);
  EXPECT_EQ(CountBelow(tre, 100.0), 5u);
  EXPECT_EQ(CountBelow({}, 2.0), 0u);
  EXPECT_FALSE(AllBelow(tre, 100.0));
  EXPECT_TRUE(AllBelow({ 0.5, 2.9 }, 3.0));
  EXPECT_FALSE(AllBelow({ 0.5, 3.0 }, 3.0));
  EXPECT_TRUE(AllBelow({}, 3.0));
}

TEST(EvaluationStatistics, CaptureRange)
{
  const std::vector<double> initial{ 0.0, 4.9, 5.0, 12.0, 14.0, 19.99, 20.0, 55.0 };
  const std::vector<bool>   success{ true, true, false, true, false, true, false, true };
  const auto                bins = SuccessByInitialTRE(initial, success);
  ASSERT_EQ(bins.size(), 5u);
  const size_t trials[5] = { 2, 1, 2, 1, 2 }, successes[5] = { 2, 0, 1, 1, 1 };
  for (size_t b = 0; b < bins.size(); ++b)
  {
    EXPECT_DOUBLE_EQ(bins[b].Lower, 5.0 * b) << "bin " << b;
    EXPECT_EQ(bins[b].Trials, trials[b]) << "bin " << b;
    EXPECT_EQ(bins[b].Successes, successes[b]) << "bin " << b;
  }
  EXPECT_DOUBLE_EQ(bins[3].Upper, 20.0);
  EXPECT_TRUE(std::isinf(bins[4].Upper));
  EXPECT_EQ(SuccessByInitialTRE(initial, success, 10.0, 2)[1].Trials, 5u); // 12 mm and above
  EXPECT_DOUBLE_EQ(LargestSuccessfulInitialTRE(initial, success), 55.0);
  EXPECT_DOUBLE_EQ(LargestSuccessfulInitialTRE({ 3.0, 9.0 }, { true, false }), 3.0);
  EXPECT_EQ(LargestSuccessfulInitialTRE({ 3.0 }, { false }), 0.0);
  EXPECT_THROW(SuccessByInitialTRE(initial, { true }), itk::ExceptionObject);
  EXPECT_THROW(SuccessByInitialTRE(initial, success, 0.0), itk::ExceptionObject);
  EXPECT_THROW(LargestSuccessfulInitialTRE({ 1.0 }, {}), itk::ExceptionObject);
}
