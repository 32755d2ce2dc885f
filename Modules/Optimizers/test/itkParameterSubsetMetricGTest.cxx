/*=========================================================================
 *
 *  SpineReg: tests of the parameter-subset metric.
 *
 *=========================================================================*/
#include "itkCMAEvolutionStrategyOptimizerv4.h"
#include "itkParameterSubsetMetric.h"
#include "itkSpineRegAnalyticCostMetric.h"
#include "itkThreadPoolPopulationEvaluator.h"

#include <gtest/gtest.h>

namespace
{
using Params = itk::ObjectToObjectMetricBase::ParametersType;

// A coupled quadratic of 5 parameters: sum w_i (x_i - c_i)^2 + (x_0 - x_3)^2 / 4.
double
CoupledCost(const Params & x)
{
  const double c[5] = { 1.0, -2.0, 3.0, 0.5, 4.0 };
  const double w[5] = { 1.0, 2.0, 0.5, 3.0, 1.5 };
  double       f = 0.0;
  for (unsigned i = 0; i < 5; ++i)
  {
    f += w[i] * (x[i] - c[i]) * (x[i] - c[i]);
  }
  return f + 0.25 * (x[0] - x[3]) * (x[0] - x[3]);
}

Params
MakeFull()
{
  Params       full(5);
  const double v[5] = { 0.3, 0.7, -1.1, 2.0, 0.9 };
  for (unsigned i = 0; i < 5; ++i)
  {
    full[i] = v[i];
  }
  return full;
}

itk::ParameterSubsetMetric::Pointer
MakeSubset(itk::AnalyticCostMetric * inner, const std::vector<unsigned> & active)
{
  auto subset = itk::ParameterSubsetMetric::New();
  subset->SetMetric(inner);
  subset->SetFullParameters(MakeFull());
  subset->SetActiveParameters(active);
  subset->Initialize();
  return subset;
}
} // namespace

TEST(ParameterSubsetMetric, WritesTheActiveEntriesAndKeepsTheOthers)
{
  auto inner = itk::AnalyticCostMetric::New();
  inner->SetCost(CoupledCost, 5);
  auto subset = MakeSubset(inner, { 3, 1 });
  ASSERT_EQ(subset->GetNumberOfParameters(), 2u);
  // The start is the full vector's active entries, in the given order.
  EXPECT_EQ(subset->GetParameters()[0], 2.0);
  EXPECT_EQ(subset->GetParameters()[1], 0.7);
  EXPECT_DOUBLE_EQ(subset->GetValue(), CoupledCost(MakeFull()));

  Params p(2);
  p[0] = -4.0;
  p[1] = 5.0;
  subset->SetParameters(p);
  Params expected = MakeFull();
  expected[3] = -4.0;
  expected[1] = 5.0;
  for (unsigned i = 0; i < 5; ++i)
  {
    EXPECT_EQ(inner->GetParameters()[i], expected[i]) << i;
  }
  EXPECT_DOUBLE_EQ(subset->GetValue(), CoupledCost(expected));

  // The derivative is the full one's active entries (v4 sign: downhill).
  itk::ObjectToObjectMetricBase::DerivativeType d, dFull;
  double                                        v = 0.0, vFull = 0.0;
  subset->GetValueAndDerivative(v, d);
  inner->GetValueAndDerivative(vFull, dFull);
  ASSERT_EQ(d.GetSize(), 2u);
  EXPECT_EQ(v, vFull);
  EXPECT_EQ(d[0], dFull[3]);
  EXPECT_EQ(d[1], dFull[1]);
  // Analytic: -df/dx3 = -(6 (x3 - 0.5) - 0.5 (x0 - x3)) at x0 = 0.3, x3 = -4.
  EXPECT_NEAR(d[0], -(6.0 * (-4.5) - 0.5 * (0.3 + 4.0)), 1e-5);

  // UpdateTransformParameters moves the active entries by factor * derivative.
  subset->UpdateTransformParameters(d, 0.1);
  EXPECT_NEAR(inner->GetParameters()[3], -4.0 + 0.1 * d[0], 1e-12);
  EXPECT_EQ(inner->GetParameters()[2], MakeFull()[2]);
}

TEST(ParameterSubsetMetric, CMAESMinimisesTheSubsetAloneOnAnyNumberOfThreads)
{
  // x0 and x3 searched with x1, x2, x4 held: the optimum of the restricted
  // quadratic: 2.5 x0 - 0.5 x3 = 2 and 6.5 x3 - 0.5 x0 = 3.
  const double x3 = 3.4 / 6.4;
  const double x0 = (2.0 + 0.5 * x3) / 2.5;
  Params       results[2];
  for (unsigned threads : { 1u, 2u })
  {
    auto inner = itk::AnalyticCostMetric::New();
    inner->SetCost(CoupledCost, 5);
    auto subset = MakeSubset(inner, { 0, 3 });
    auto pool = itk::ThreadPoolPopulationEvaluator::New();
    pool->SetNumberOfWorkUnits(threads);
    itk::ParameterSubsetMetric * parent = subset;
    pool->SetMetricFactory([parent]() {
      itk::ParameterSubsetMetric::Pointer c = parent->Clone();
      return itk::ObjectToObjectMetricBase::Pointer(c.GetPointer());
    });
    auto optimizer = itk::CMAEvolutionStrategyOptimizerv4::New();
    optimizer->SetMetric(subset);
    optimizer->SetPopulationEvaluator(pool);
    optimizer->SetInitialSigma(1.0);
    optimizer->SetSeed(5);
    optimizer->SetMaximumNumberOfEvaluations(3000);
    optimizer->SetParametersTolerance(1e-8);
    optimizer->SetFunctionTolerance(1e-14);
    optimizer->StartOptimization();
    results[threads - 1] = optimizer->GetCurrentPosition();
    EXPECT_NEAR(results[threads - 1][0], x0, 1e-3);
    EXPECT_NEAR(results[threads - 1][1], x3, 1e-3);
    // The wrapped metric's other entries never moved.
    subset->SetParameters(results[threads - 1]);
    EXPECT_EQ(inner->GetParameters()[1], MakeFull()[1]);
    EXPECT_EQ(inner->GetParameters()[2], MakeFull()[2]);
    EXPECT_EQ(inner->GetParameters()[4], MakeFull()[4]);
  }
  EXPECT_EQ(results[0][0], results[1][0]);
  EXPECT_EQ(results[0][1], results[1][1]);
}

TEST(ParameterSubsetMetric, BadSetUpThrows)
{
  auto inner = itk::AnalyticCostMetric::New();
  inner->SetCost(CoupledCost, 5);
  auto subset = itk::ParameterSubsetMetric::New();
  EXPECT_THROW(subset->Initialize(), itk::ExceptionObject); // no metric
  subset->SetMetric(inner);
  subset->SetFullParameters(Params(4));
  subset->SetActiveParameters({ 0 });
  EXPECT_THROW(subset->Initialize(), itk::ExceptionObject); // full vector of the wrong size
  subset->SetFullParameters(MakeFull());
  subset->SetActiveParameters({});
  EXPECT_THROW(subset->Initialize(), itk::ExceptionObject); // nothing active
  subset->SetActiveParameters({ 1, 5 });
  EXPECT_THROW(subset->Initialize(), itk::ExceptionObject); // out of range
  subset->SetActiveParameters({ 2, 2 });
  EXPECT_THROW(subset->Initialize(), itk::ExceptionObject); // repeated
  EXPECT_THROW(subset->GetValue(), itk::ExceptionObject);   // not initialised
  subset->SetActiveParameters({ 2, 4 });
  subset->Initialize();
  Params wrong(3);
  EXPECT_THROW(subset->SetParameters(wrong), itk::ExceptionObject);
}
