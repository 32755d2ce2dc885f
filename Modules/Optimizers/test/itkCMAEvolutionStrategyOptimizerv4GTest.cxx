/*=========================================================================
 *
 *  SpineReg: tests of the ITK v4 CMA-ES optimiser.
 *
 *=========================================================================*/
#include "itkCMAEvolutionStrategyOptimizerv4.h"
#include "itkSpineRegAnalyticCostMetric.h"
#include "itkThreadPoolPopulationEvaluator.h"

#include "itkCommand.h"
#include "itkEuclideanDistancePointSetToPointSetMetricv4.h"
#include "itkEuler3DTransform.h"
#include "itkPointSet.h"

#include <gtest/gtest.h>

#include <cmath>

namespace
{
using Optimizer = itk::CMAEvolutionStrategyOptimizerv4;
using Params = Optimizer::ParametersType;

/** Rigid-like quadratic: rotations in rad (target 0.1, -0.2, 0.05), translations
 * in mm (target 12, -30, 7), weighted so 1 mm ~ 0.01 rad. */
double
PoseCost(const Params & p)
{
  const double t[6] = { 0.1, -0.2, 0.05, 12.0, -30.0, 7.0 };
  const double w[6] = { 1.0, 1.0, 1.0, 1e-4, 1e-4, 1e-4 };
  double       f = 0.0;
  for (unsigned i = 0; i < 6; ++i)
  {
    f += w[i] * (p[i] - t[i]) * (p[i] - t[i]);
  }
  return f;
}

Optimizer::ScalesType
PoseScales()
{
  Optimizer::ScalesType s(6);
  s.Fill(1.0);
  s[3] = s[4] = s[5] = 0.01; // 1 scaled unit = 100 mm
  return s;
}

// ---- A real ITK pipeline: rigid point-set registration with Euler3DTransform.
using PointSetType = itk::PointSet<double, 3>;
using PSMetric = itk::EuclideanDistancePointSetToPointSetMetricv4<PointSetType>;
using TransformType = itk::Euler3DTransform<double>;

PointSetType::Pointer
MakeCloud()
{
  auto ps = PointSetType::New();
  for (unsigned i = 0; i < 60; ++i)
  {
    PointSetType::PointType p;
    p[0] = 30.0 * std::sin(0.7 * i);
    p[1] = 20.0 * std::cos(1.3 * i) + 0.2 * i;
    p[2] = 15.0 * std::sin(0.37 * i + 1.0) - 0.3 * i;
    ps->SetPoint(i, p);
  }
  return ps;
}

/** Moving = fixed mapped by the true pose (the moving transform maps fixed
 * points into the moving space), so the metric is
 * zero at the true Euler parameters. */
itk::ObjectToObjectMetricBase::Pointer
MakePointSetMetric(const Params & truth)
{
  auto fixed = MakeCloud();
  auto truthT = TransformType::New();
  truthT->SetParameters(truth);
  auto moving = PointSetType::New();
  for (unsigned i = 0; i < fixed->GetNumberOfPoints(); ++i)
  {
    moving->SetPoint(i, truthT->TransformPoint(fixed->GetPoint(i)));
  }
  auto metric = PSMetric::New();
  metric->SetFixedPointSet(fixed);
  metric->SetMovingPointSet(moving);
  auto t = TransformType::New();
  t->SetIdentity();
  metric->SetMovingTransform(t);
  metric->Initialize();
  return metric.GetPointer();
}

Params
TruePose()
{
  Params p(6);
  p[0] = 0.15;
  p[1] = -0.1;
  p[2] = 0.2;
  p[3] = 8.0;
  p[4] = -5.0;
  p[5] = 12.0;
  return p;
}
} // namespace

TEST(CMAEvolutionStrategyOptimizerv4, BasicObjectAndDefaults)
{
  auto opt = Optimizer::New();
  EXPECT_STREQ(opt->GetNameOfClass(), "CMAEvolutionStrategyOptimizerv4");
  EXPECT_EQ(opt->GetInitialSigma(), 0.3);
  EXPECT_EQ(opt->GetPopulationSize(), 0u);
  EXPECT_EQ(opt->GetNumberOfRestarts(), 0u);
  EXPECT_EQ(opt->GetMaximumNumberOfEvaluations(), 10000u);
  std::ostringstream os;
  opt->Print(os);
  EXPECT_NE(os.str().find("InitialSigma"), std::string::npos);
  EXPECT_THROW(opt->StartOptimization(), itk::ExceptionObject); // no metric
}

TEST(CMAEvolutionStrategyOptimizerv4, HonoursScalesAndFindsTheMinimum)
{
  auto metric = itk::AnalyticCostMetric::New();
  metric->SetCost(&PoseCost, 6);
  auto opt = Optimizer::New();
  opt->SetMetric(metric);
  opt->SetScales(PoseScales());
  opt->SetInitialSigma(0.2);
  opt->SetSeed(1);
  opt->SetMaximumNumberOfEvaluations(5000);
  opt->SetTargetValue(1e-12);

  unsigned iterations = 0;
  double   lastBest = std::numeric_limits<double>::infinity();
  bool     monotone = true, positionIsBest = true;
  auto     observer = itk::CStyleCommand::New();
  struct Ctx
  {
    Optimizer * opt;
    unsigned *  it;
    double *    last;
    bool *      mono;
    bool *      pos;
  } ctx{ opt, &iterations, &lastBest, &monotone, &positionIsBest };
  observer->SetClientData(&ctx);
  observer->SetCallback([](itk::Object *, const itk::EventObject &, void * d) {
    auto * c = static_cast<Ctx *>(d);
    ++*c->it;
    const double v = c->opt->GetCurrentMetricValue();
    *c->mono = *c->mono && v <= *c->last;
    *c->last = v;
    *c->pos = *c->pos && PoseCost(c->opt->GetCurrentPosition()) == v && v == c->opt->GetBestValue();
  });
  opt->AddObserver(itk::IterationEvent(), observer);
  opt->StartOptimization();

  EXPECT_LE(opt->GetBestValue(), 1e-12) << opt->GetStopConditionDescription();
  const Params & best = opt->GetCurrentPosition();
  EXPECT_NEAR(best[0], 0.1, 1e-4);
  EXPECT_NEAR(best[3], 12.0, 1e-2);
  EXPECT_NEAR(best[4], -30.0, 1e-2);
  EXPECT_EQ(iterations, opt->GetCurrentIteration());
  EXPECT_TRUE(monotone);
  EXPECT_TRUE(positionIsBest);
  EXPECT_NE(opt->GetStopConditionDescription().find("TargetValue"), std::string::npos);
  EXPECT_LE(opt->GetNumberOfEvaluations(), 5000u);
  EXPECT_EQ(opt->GetNumberOfEvaluations(), metric->GetNumberOfCalls());
}

TEST(CMAEvolutionStrategyOptimizerv4, InitialSigmaIsInScaledUnits)
{
  // One generation of 400 members from x0 = 0: the sample sd of each
  // parameter is InitialSigma / scale (0.2 rad, 20 mm).
  auto metric = itk::AnalyticCostMetric::New();
  metric->SetCost(&PoseCost, 6);
  metric->SetRecordPoints(true);
  auto opt = Optimizer::New();
  opt->SetMetric(metric);
  opt->SetScales(PoseScales());
  opt->SetInitialSigma(0.2);
  opt->SetPopulationSize(400);
  opt->SetNumberOfIterations(1);
  opt->StartOptimization();
  const auto & pts = metric->GetRecordedPoints();
  ASSERT_EQ(pts.size(), 400u);
  for (unsigned i = 0; i < 6; ++i)
  {
    double s2 = 0.0;
    for (const auto & p : pts)
    {
      s2 += p[i] * p[i];
    }
    const double sd = std::sqrt(s2 / pts.size());
    const double expected = i < 3 ? 0.2 : 20.0;
    EXPECT_NEAR(sd, expected, 0.12 * expected) << "parameter " << i;
  }
}

TEST(CMAEvolutionStrategyOptimizerv4, BoundsInParameterUnits)
{
  auto metric = itk::AnalyticCostMetric::New();
  metric->SetCost(&PoseCost, 6);
  metric->SetRecordPoints(true);
  auto opt = Optimizer::New();
  opt->SetMetric(metric);
  opt->SetScales(PoseScales());
  opt->SetSeed(3);
  Params lo(6), hi(6);
  lo.Fill(-0.5);
  hi.Fill(0.5);
  for (unsigned i = 3; i < 6; ++i)
  {
    lo[i] = -20.0;
    hi[i] = 10.0; // the optimum's t_x = 12 mm is outside: expect 10
  }
  opt->SetLowerBounds(lo);
  opt->SetUpperBounds(hi);
  opt->SetMaximumNumberOfEvaluations(6000);
  const Params start = metric->GetParameters();
  for (bool reflect : { true, false })
  {
    Params x0 = start;
    metric->SetParameters(x0);
    opt->SetReflectAtBounds(reflect);
    opt->StartOptimization();
    for (const auto & p : metric->GetRecordedPoints())
    {
      for (unsigned i = 0; i < 6; ++i)
      {
        ASSERT_GE(p[i], lo[i]);
        ASSERT_LE(p[i], hi[i]);
      }
    }
    // Reflection converges onto active bounds; resampling gets close.
    const double   tol = reflect ? 1e-3 : 0.2;
    const Params & best = opt->GetCurrentPosition();
    EXPECT_NEAR(best[3], 10.0, tol) << "reflect " << reflect;
    EXPECT_NEAR(best[4], -20.0, tol) << "reflect " << reflect;
    EXPECT_NEAR(best[5], 7.0, 10 * tol) << "reflect " << reflect;
    EXPECT_NEAR(best[1], -0.2, tol) << "reflect " << reflect;
  }
  // Inconsistent bounds and a start outside them are reported.
  Params shortB(3);
  shortB.Fill(1.0);
  opt->SetUpperBounds(shortB);
  EXPECT_THROW(opt->StartOptimization(), itk::ExceptionObject);
  hi.Fill(-1.0);
  lo.Fill(-2.0);
  opt->SetLowerBounds(lo);
  opt->SetUpperBounds(hi);
  Params zero(6);
  zero.Fill(0.0);
  metric->SetParameters(zero);
  EXPECT_THROW(opt->StartOptimization(), itk::ExceptionObject);
}

TEST(CMAEvolutionStrategyOptimizerv4, BadScalesAndSigmaThrow)
{
  auto metric = itk::AnalyticCostMetric::New();
  metric->SetCost(&PoseCost, 6);
  auto opt = Optimizer::New();
  opt->SetMetric(metric);
  Optimizer::ScalesType s = PoseScales();
  s[2] = 0.0;
  opt->SetScales(s);
  EXPECT_THROW(opt->StartOptimization(), itk::ExceptionObject);
  opt->SetScales(PoseScales());
  opt->SetInitialSigma(-1.0);
  EXPECT_THROW(opt->StartOptimization(), itk::ExceptionObject);
}

TEST(CMAEvolutionStrategyOptimizerv4, MetricErrorsReachTheCaller)
{
  auto metric = itk::AnalyticCostMetric::New();
  metric->SetCost(
    [](const Params & p) {
      if (p[3] > 40.0)
      {
        throw std::runtime_error("outside the CT");
      }
      return PoseCost(p);
    },
    6);
  auto opt = Optimizer::New();
  opt->SetMetric(metric);
  opt->SetScales(PoseScales());
  opt->SetInitialSigma(0.5); // 50 mm: some member crosses 40 mm soon
  try
  {
    opt->StartOptimization();
    FAIL() << "no exception";
  }
  catch (const itk::ExceptionObject & e)
  {
    EXPECT_NE(std::string(e.GetDescription()).find("outside the CT"), std::string::npos);
  }
}

TEST(CMAEvolutionStrategyOptimizerv4, RecoversARigidPoseIdenticallyOnAnyNumberOfThreads)
{
  const Params truth = TruePose();
  Params       bestSerial;
  double       valueSerial = 0.0;
  for (unsigned threads : { 0u, 2u, 3u })
  {
    itk::ObjectToObjectMetricBase::Pointer metric = MakePointSetMetric(truth);
    auto                                   opt = Optimizer::New();
    opt->SetMetric(metric);
    opt->SetScales(PoseScales());
    opt->SetInitialSigma(0.1); // 0.1 rad, 10 mm
    opt->SetSeed(42);
    opt->SetMaximumNumberOfEvaluations(4000);
    opt->SetTargetValue(1e-10);
    if (threads > 0)
    {
      auto pool = itk::ThreadPoolPopulationEvaluator::New();
      pool->SetNumberOfWorkUnits(threads);
      pool->SetMetricFactory([&truth]() { return MakePointSetMetric(truth); });
      opt->SetPopulationEvaluator(pool);
    }
    opt->StartOptimization();
    const Params best = opt->GetCurrentPosition();
    for (unsigned i = 0; i < 3; ++i)
    {
      EXPECT_NEAR(best[i], truth[i], 1e-4) << "threads " << threads;
      EXPECT_NEAR(best[i + 3], truth[i + 3], 1e-3) << "threads " << threads;
    }
    // The optimiser's metric (and so its transform) ends at the best pose.
    EXPECT_EQ(metric->GetParameters(), best);
    if (threads == 0)
    {
      bestSerial = best;
      valueSerial = opt->GetBestValue();
    }
    else
    {
      EXPECT_EQ(best, bestSerial) << "threads " << threads;
      EXPECT_EQ(opt->GetBestValue(), valueSerial) << "threads " << threads;
    }
  }
}

namespace
{
/** Rastrigin in 2-D about (1, -2): local minima at every integer offset, the global one 0 there. */
double
RastriginCost(const Params & p)
{
  double f = 20.0;
  for (unsigned i = 0; i < 2; ++i)
  {
    const double x = p[i] - (i == 0 ? 1.0 : -2.0);
    f += x * x - 10.0 * std::cos(2.0 * itk::Math::pi * x);
  }
  return f;
}

void
ConfigureRastriginRun(Optimizer * opt, unsigned run)
{
  opt->SetInitialSigma(0.6);
  opt->SetSeed(11 + 5 * run);
  opt->SetMaximumNumberOfEvaluations(600);
  opt->SetFunctionTolerance(1e-9);
}
} // namespace

TEST(RunIndependentCMAES, KeepsTheBestOfItsRunsCountsEveryEvaluationAndReportsProgress)
{
  Params start(2);
  start[0] = 4.0;
  start[1] = 3.0;
  // Each run alone, as the helper sets it up (start, configure, metric).
  std::vector<double> single;
  std::vector<Params> singlePosition;
  itk::SizeValueType  singleEvaluations = 0;
  bool                singleConverged = true;
  for (unsigned run = 0; run < 3; ++run)
  {
    auto metric = itk::AnalyticCostMetric::New();
    metric->SetCost(&RastriginCost, 2);
    auto p = start;
    metric->SetParameters(p);
    auto opt = Optimizer::New();
    ConfigureRastriginRun(opt, run);
    opt->SetMetric(metric);
    opt->StartOptimization();
    single.push_back(opt->GetBestValue());
    singlePosition.push_back(opt->GetBestPosition());
    singleEvaluations += opt->GetNumberOfEvaluations();
    singleConverged = singleConverged && opt->GetStopConditionDescription().find("MaxEvaluations") == std::string::npos;
  }
  ASSERT_FALSE(singleConverged); // one run stops on its budget: Converged must say so
  // The seeds end in different local minima: the best of three beats at least one run.
  const auto winner = std::min_element(single.begin(), single.end()) - single.begin();
  ASSERT_LT(single[winner], *std::max_element(single.begin(), single.end()));

  auto metric = itk::AnalyticCostMetric::New();
  metric->SetCost(&RastriginCost, 2);
  std::vector<std::pair<itk::SizeValueType, double>> progress;
  unsigned                                           runEnds = 0;
  const auto                                         r = itk::spinereg::RunIndependentCMAES(metric,
                                                    start,
                                                    RastriginCost(start),
                                                    3,
                                                    nullptr,
                                                    &ConfigureRastriginRun,
                                                    [&](itk::SizeValueType e, double best, bool end) {
                                                      progress.emplace_back(e, best);
                                                      runEnds += end ? 1 : 0;
                                                    });
  EXPECT_EQ(r.BestValue, single[winner]);
  EXPECT_EQ(r.BestPosition, singlePosition[winner]);
  EXPECT_EQ(r.Evaluations, singleEvaluations);
  EXPECT_EQ(metric->GetNumberOfCalls(), singleEvaluations);
  ASSERT_EQ(r.StopConditions.size(), 3u);
  EXPECT_EQ(r.Converged, singleConverged);            // false: a run used up its 600 evaluations
  EXPECT_EQ(metric->GetParameters(), r.BestPosition); // left at the winner
  // Progress: evaluations cumulative over the runs, the best so far non-increasing from the start's value.
  EXPECT_EQ(runEnds, 3u);
  ASSERT_FALSE(progress.empty());
  EXPECT_LE(progress.front().second, RastriginCost(start));
  for (size_t k = 1; k < progress.size(); ++k)
  {
    EXPECT_GE(progress[k].first, progress[k - 1].first) << k;
    EXPECT_LE(progress[k].second, progress[k - 1].second) << k;
  }
  EXPECT_EQ(progress.back().first, r.Evaluations);
  EXPECT_EQ(progress.back().second, r.BestValue);
}

TEST(RunIndependentCMAES, KeepsTheStartWhenNoRunBeatsItAndChecksItsInput)
{
  Params start(2);
  start[0] = 4.0;
  start[1] = 3.0;
  auto metric = itk::AnalyticCostMetric::New();
  metric->SetCost(&RastriginCost, 2);
  // A start value below anything the function takes (Rastrigin >= 0): the start wins; 0 runs count as 1.
  const auto r = itk::spinereg::RunIndependentCMAES(metric, start, -1.0, 0, nullptr, &ConfigureRastriginRun, {});
  EXPECT_EQ(r.BestValue, -1.0);
  EXPECT_EQ(r.BestPosition, start);
  EXPECT_EQ(metric->GetParameters(), start);
  EXPECT_EQ(r.StopConditions.size(), 1u);
  EXPECT_GT(r.Evaluations, 0u);
  EXPECT_THROW(itk::spinereg::RunIndependentCMAES(nullptr, start, 0.0, 1, nullptr, {}, {}), itk::ExceptionObject);
}
