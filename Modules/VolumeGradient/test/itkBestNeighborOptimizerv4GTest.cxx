/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkVolumeGradientMetricFixture.h"


using namespace vgtest;

namespace
{
/** f(x) = sum_k w_k (x_k - c_k)^2, for the optimiser tests. */
class QuadraticMetric : public itk::ObjectToObjectMetricBaseTemplate<double>
{
public:
  using Self = QuadraticMetric;
  using Pointer = itk::SmartPointer<Self>;
  itkNewMacro(Self);
  ParametersType p{ 3 }, c{ 3 }, w{ 3 };
  QuadraticMetric()
  {
    p.Fill(0.0);
    c[0] = 3.0;
    c[1] = -40.0;
    c[2] = 0.7;
    w[0] = 1.0;
    w[1] = 0.01;
    w[2] = 100.0;
  }
  void
  Initialize() override
  {}
  MeasureType
  GetValue() const override
  {
    double s = 0;
    for (unsigned k = 0; k < 3; ++k)
      s += w[k] * (p[k] - c[k]) * (p[k] - c[k]);
    return s;
  }
  void
  GetDerivative(DerivativeType & d) const override
  {
    d.SetSize(3);
    for (unsigned k = 0; k < 3; ++k)
      d[k] = -2 * w[k] * (p[k] - c[k]);
  }
  void
  GetValueAndDerivative(MeasureType & v, DerivativeType & d) const override
  {
    v = GetValue();
    GetDerivative(d);
  }
  NumberOfParametersType
  GetNumberOfParameters() const override
  {
    return 3;
  }
  NumberOfParametersType
  GetNumberOfLocalParameters() const override
  {
    return 3;
  }
  void
  SetParameters(ParametersType & q) override
  {
    p = q;
  }
  const ParametersType &
  GetParameters() const override
  {
    return p;
  }
  bool
  HasLocalSupport() const override
  {
    return false;
  }
  void
  UpdateTransformParameters(const DerivativeType & d, ParametersValueType f) override
  {
    for (unsigned k = 0; k < 3; ++k)
      p[k] += f * d[k];
  }
};
} // namespace

namespace
{
// A best-neighbour optimiser on a QuadraticMetric's parameters with unit
// scales, an initial step of 1 and a final step of 1e-3, evaluating batches by f.
itk::BestNeighborOptimizerv4::Pointer
UnitStepOptimizer(QuadraticMetric * m, const itk::BestNeighborOptimizerv4::BatchEvaluatorType & f)
{
  auto                             opt = itk::BestNeighborOptimizerv4::New();
  itk::OptimizerParameters<double> scales(3);
  scales.Fill(1.0);
  opt->SetMetric(m);
  opt->SetScales(scales);
  opt->SetBatchEvaluator(f);
  opt->SetInitialStepLength(1.0);
  opt->SetMinimumStepLength(1e-3);
  return opt;
}
} // namespace

TEST(BestNeighborOptimizerv4, PatternMovesFollowADiagonalValley)
{
  // f = 0.1 (x0 + x1 - 20)^2 + 10 (x0 - x1)^2 + 10 x2^2: a narrow valley
  // along the diagonal x0 = x1, minimum at (10, 10, 0). Axis moves crawl down
  // it (a step above 0.4 along one axis climbs the valley's wall); the pattern moves follow it with far fewer
  // evaluations.
  auto valley = [](const itk::BestNeighborOptimizerv4::PopulationType & pop,
                   itk::BestNeighborOptimizerv4::ValuesType &           values) {
    values.resize(pop.size());
    for (size_t k = 0; k < pop.size(); ++k)
    {
      const double u = pop[k][0] + pop[k][1] - 20.0, v = pop[k][0] - pop[k][1];
      values[k] = 0.1 * u * u + 10.0 * v * v + 10.0 * pop[k][2] * pop[k][2];
    }
  };
  itk::SizeValueType evaluations[2];
  for (int pattern = 0; pattern < 2; ++pattern)
  {
    auto m = QuadraticMetric::New();
    auto opt = UnitStepOptimizer(m, valley);
    opt->SetMaximumNumberOfEvaluations(100000);
    opt->SetPatternMoves(pattern == 1);
    EXPECT_EQ(opt->GetPatternMoves(), pattern == 1);
    opt->StartOptimization();
    const auto & x = m->GetParameters();
    EXPECT_NEAR(x[0], 10.0, 0.05) << "pattern " << pattern;
    EXPECT_NEAR(x[1], 10.0, 0.05) << "pattern " << pattern;
    EXPECT_NEAR(x[2], 0.0, 1e-3) << "pattern " << pattern;
    EXPECT_EQ(opt->GetStopCondition(), itk::BestNeighborOptimizerv4::StopConditionEnum::MinimumStepReached);
    evaluations[pattern] = opt->GetNumberOfEvaluations();
  }
  EXPECT_LT(evaluations[1] * 3, evaluations[0])
    << evaluations[1] << " with pattern moves, " << evaluations[0] << " without";
}

TEST(BestNeighborOptimizerv4, PatternMovesStayFiniteAlongAnEndlessSlope)
{
  // f = -x0 - x1 + 10 x2^2 decreases without end along the diagonal (as a
  // single view's measure can along its rays): the pattern moves must not
  // double their way to an infinite position. Each is at most 64 initial
  // steps, so 2000 evaluations move the search a bounded, finite distance.
  auto slope = [](const itk::BestNeighborOptimizerv4::PopulationType & pop,
                  itk::BestNeighborOptimizerv4::ValuesType &           values) {
    values.resize(pop.size());
    for (size_t k = 0; k < pop.size(); ++k)
    {
      values[k] = -pop[k][0] - pop[k][1] + 10.0 * pop[k][2] * pop[k][2];
    }
  };
  auto m = QuadraticMetric::New();
  auto opt = UnitStepOptimizer(m, slope);
  opt->SetMaximumNumberOfEvaluations(2000);
  opt->SetPatternMoves(true);
  opt->StartOptimization();
  const auto & x = m->GetParameters();
  EXPECT_TRUE(std::isfinite(x[0]) && std::isfinite(x[1]) && std::isfinite(x[2]));
  EXPECT_GT(x[0] + x[1], 100.0); // it does follow the slope
  EXPECT_LT(x[0] + x[1], 2000.0 * 64.0 * 2.0);
  EXPECT_EQ(opt->GetStopCondition(), itk::BestNeighborOptimizerv4::StopConditionEnum::MaximumEvaluationsReached);
}

TEST(BestNeighborOptimizerv4, FindsTheMinimumWithScalesAndStepHalving)
{
  auto m = QuadraticMetric::New();
  auto opt = itk::BestNeighborOptimizerv4::New();
  opt->SetMetric(m);
  itk::OptimizerParameters<double> scales(3);
  scales[0] = 1.0;
  scales[1] = 0.1; // step 1 moves parameter 1 by 10
  scales[2] = 10.0;
  opt->SetScales(scales);
  opt->SetInitialStepLength(2.0);
  opt->SetMinimumStepLength(1e-4);
  opt->StartOptimization();
  const auto & x = m->GetParameters();
  EXPECT_NEAR(x[0], 3.0, 1e-3);
  EXPECT_NEAR(x[1], -40.0, 1e-2);
  EXPECT_NEAR(x[2], 0.7, 1e-4);
  EXPECT_EQ(opt->GetStopCondition(), itk::BestNeighborOptimizerv4::StopConditionEnum::MinimumStepReached);
  EXPECT_LT(opt->GetCurrentStepLength(), 1e-4);
  EXPECT_NEAR(opt->GetValue(), m->GetValue(), 1e-12);
  EXPECT_GT(opt->GetInitialValue(), opt->GetValue());
  // evaluation budget
  m->p.Fill(0.0);
  opt->SetMaximumNumberOfEvaluations(25);
  opt->StartOptimization();
  EXPECT_LE(opt->GetNumberOfEvaluations(), 25u);
  EXPECT_EQ(opt->GetStopCondition(), itk::BestNeighborOptimizerv4::StopConditionEnum::MaximumEvaluationsReached);
  // batch evaluator: same path as the serial one
  m->p.Fill(0.0);
  opt->SetMaximumNumberOfEvaluations(100000);
  size_t batches = 0;
  opt->SetBatchEvaluator(
    [&](const itk::BestNeighborOptimizerv4::PopulationType & pop, itk::BestNeighborOptimizerv4::ValuesType & values) {
      ++batches;
      auto q = QuadraticMetric::New();
      values.resize(pop.size());
      for (size_t k = 0; k < pop.size(); ++k)
      {
        auto pk = pop[k];
        q->SetParameters(pk);
        values[k] = q->GetValue();
      }
    });
  opt->StartOptimization();
  EXPECT_GT(batches, 10u);
  EXPECT_NEAR(m->GetParameters()[1], -40.0, 1e-2);
  // a PopulationEvaluator (SpineRegOptimizers) takes precedence
  auto q = QuadraticMetric::New();
  auto ev = itk::SerialPopulationEvaluator::New();
  ev->SetMetric(q);
  opt->SetPopulationEvaluator(ev);
  m->p.Fill(0.0);
  const size_t batchesBefore = batches;
  opt->StartOptimization();
  EXPECT_EQ(batches, batchesBefore);
  EXPECT_EQ(ev->GetNumberOfEvaluations(), opt->GetNumberOfEvaluations());
  EXPECT_NEAR(m->GetParameters()[2], 0.7, 1e-4);
}

TEST(BestNeighborOptimizerv4, ThreadPoolEvaluatorWithMetricClones)
{
  const auto & F = Fixture();
  auto         m = F.Metric(VolumeGradientImageToImageMetric::ModeEnum::VGC, 2);
  auto         p = m->GetParameters();
  p[4] += 2.0;
  m->SetParameters(p);
  auto ev = itk::ThreadPoolPopulationEvaluator::New();
  ev->SetNumberOfWorkUnits(2);
  ev->SetMetricFactory([&]() -> itk::ObjectToObjectMetricBase::Pointer {
    auto c = F.Metric(VolumeGradientImageToImageMetric::ModeEnum::VGC, 2);
    return c.GetPointer();
  });
  itk::OptimizerParameters<double> scales(6);
  for (unsigned k = 0; k < 3; ++k)
  {
    scales[k] = 180.0 / M_PI;
    scales[k + 3] = 1.0;
  }
  auto opt = itk::BestNeighborOptimizerv4::New();
  opt->SetMetric(m);
  opt->SetScales(scales);
  opt->SetPopulationEvaluator(ev);
  opt->SetInitialStepLength(1.0);
  opt->SetMinimumStepLength(0.1);
  opt->StartOptimization();
  EXPECT_NEAR(m->GetParameters()[4], F.truth->GetParameters()[4], 0.5);
  EXPECT_EQ(ev->GetNumberOfEvaluations(), opt->GetNumberOfEvaluations());
}

TEST(BestNeighborOptimizerv4, ThreadedNeighboursGiveTheSamePath)
{
  const auto &                     F = Fixture();
  itk::OptimizerParameters<double> scales(6);
  for (unsigned k = 0; k < 3; ++k)
  {
    scales[k] = 180.0 / M_PI;
    scales[k + 3] = 1.0;
  }
  std::vector<VolumeGradientImageToImageMetric::ParametersType> results;
  for (unsigned threads : { 1u, 2u, 3u })
  {
    auto m = F.Metric(VolumeGradientImageToImageMetric::ModeEnum::VGC, 2);
    auto p = m->GetParameters();
    p[3] += 3.0;
    p[1] += 0.05;
    m->SetParameters(p);
    auto ev = itk::VolumeGradientPopulationEvaluator::New();
    ev->SetMetric(m);
    ev->SetNumberOfWorkUnits(threads);
    auto opt = itk::BestNeighborOptimizerv4::New();
    opt->SetMetric(m);
    opt->SetScales(scales);
    opt->SetPopulationEvaluator(ev);
    opt->SetInitialStepLength(2.0);
    opt->SetMinimumStepLength(0.1);
    opt->StartOptimization();
    results.push_back(m->GetParameters());
  }
  for (unsigned k = 0; k < 6; ++k)
  {
    EXPECT_EQ(results[0][k], results[1][k]);
    EXPECT_EQ(results[0][k], results[2][k]);
  }
}

TEST(BestNeighborOptimizerv4, SearchDirectionsKeepTheSearchInTheirSubspace)
{
  // The QuadraticMetric (minimum (3, -40, 0.7), weights 1, 0.01, 100) searched
  // along (1, 0, 1) and (0, 1, 0) from the origin: the search stays on the
  // plane x0 = x2 and finds the minimum there, x0 = x2 = (3 + 100 0.7) / 101,
  // x1 = -40; along the axes it would reach (3, -40, 0.7).
  for (int pattern = 0; pattern < 2; ++pattern)
  {
    auto                                          m = QuadraticMetric::New();
    auto                                          opt = itk::BestNeighborOptimizerv4::New();
    itk::OptimizerParameters<double>              scales(3);
    std::vector<itk::OptimizerParameters<double>> directions(2, itk::OptimizerParameters<double>(3, 0.0));
    scales.Fill(1.0);
    scales[1] = 0.1; // a step of 1 moves x1 by 10: the directions are in scaled units
    directions[0][0] = 2.0;
    directions[0][2] = 2.0; // normalised by the optimiser
    directions[1][1] = 1.0;
    opt->SetMetric(m);
    opt->SetScales(scales);
    opt->SetInitialStepLength(1.0);
    opt->SetMinimumStepLength(1e-5);
    opt->SetMaximumNumberOfEvaluations(100000);
    opt->SetPatternMoves(pattern == 1);
    opt->SetSearchDirections(directions);
    EXPECT_EQ(opt->GetSearchDirections().size(), 2u);
    opt->StartOptimization();
    const auto & x = m->GetParameters();
    EXPECT_EQ(x[0], x[2]) << "pattern " << pattern;
    EXPECT_NEAR(x[0], 73.0 / 101.0, 1e-4) << "pattern " << pattern;
    EXPECT_NEAR(x[1], -40.0, 1e-3) << "pattern " << pattern;
    EXPECT_EQ(opt->GetStopCondition(), itk::BestNeighborOptimizerv4::StopConditionEnum::MinimumStepReached);
  }
  // Bad directions: the wrong size, zero, not finite.
  auto m = QuadraticMetric::New();
  auto opt = UnitStepOptimizer(m, nullptr);
  for (const auto & d : { itk::OptimizerParameters<double>(2, 1.0),
                          itk::OptimizerParameters<double>(3, 0.0),
                          itk::OptimizerParameters<double>(3, std::nan("")) })
  {
    opt->SetSearchDirections({ d });
    EXPECT_THROW(opt->StartOptimization(), itk::ExceptionObject);
  }
}
