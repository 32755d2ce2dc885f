/*=========================================================================
 *
 *  SpineReg: tests of the serial and thread-pool population evaluators.
 *
 *=========================================================================*/
#include "itkSerialPopulationEvaluator.h"
#include "itkSpineRegAnalyticCostMetric.h"
#include "itkSpineRegMPIContext.h"
#include "itkThreadPoolPopulationEvaluator.h"

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <thread>

namespace
{
using Params = itk::PopulationEvaluator::ParametersType;

double
Cost(const Params & p)
{
  double f = 0.0;
  for (unsigned i = 0; i < p.GetSize(); ++i)
  {
    f += (i + 1.0) * std::sin(p[i]) * std::sin(p[i]) + 0.1 * p[i];
  }
  return f;
}

itk::PopulationEvaluator::PopulationType
MakePopulation(unsigned count, unsigned n)
{
  itk::PopulationEvaluator::PopulationType pop(count, Params(n));
  for (unsigned k = 0; k < count; ++k)
  {
    for (unsigned i = 0; i < n; ++i)
    {
      pop[k][i] = 0.37 * k - 0.11 * i * i + 0.01 * k * i;
    }
  }
  return pop;
}

/** A metric that computes a slow cost from state set by SetParameters and
 * detects (and counts) being used by two threads at once. */
std::atomic<int> g_Overlaps{ 0 };
itk::ObjectToObjectMetricBase::Pointer
MakeGuardedMetric(unsigned n)
{
  auto busy = std::make_shared<std::atomic<int>>(0);
  auto m = itk::AnalyticCostMetric::New();
  m->SetCost(
    [busy](const Params & p) {
      if (busy->fetch_add(1) != 0)
      {
        ++g_Overlaps;
      }
      std::this_thread::sleep_for(std::chrono::microseconds(200));
      const double v = Cost(p);
      busy->fetch_sub(1);
      return v;
    },
    n);
  return m.GetPointer();
}
} // namespace

TEST(PopulationEvaluator, SerialMatchesDirectEvaluation)
{
  auto metric = itk::AnalyticCostMetric::New();
  metric->SetCost(&Cost, 4);
  auto eval = itk::SerialPopulationEvaluator::New();
  eval->SetMetric(metric);
  EXPECT_EQ(eval->GetNumberOfParameters(), 4u);
  EXPECT_EQ(eval->GetNumberOfWorkers(), 1u);
  const auto                           pop = MakePopulation(7, 4);
  itk::PopulationEvaluator::ValuesType v;
  eval->Evaluate(pop, v);
  ASSERT_EQ(v.size(), 7u);
  for (unsigned k = 0; k < 7; ++k)
  {
    EXPECT_EQ(v[k], Cost(pop[k]));
  }
  EXPECT_EQ(eval->GetNumberOfEvaluations(), 7u);
  EXPECT_EQ(eval->EvaluateOne(pop[3]), Cost(pop[3]));
  eval->Evaluate({}, v);
  EXPECT_TRUE(v.empty());
}

TEST(PopulationEvaluator, ThreadPoolIsIdenticalForAnyThreadCountAndUsesClonesExclusively)
{
  const auto                           pop = MakePopulation(23, 5);
  itk::PopulationEvaluator::ValuesType reference;
  {
    auto m = itk::AnalyticCostMetric::New();
    m->SetCost(&Cost, 5);
    auto s = itk::SerialPopulationEvaluator::New();
    s->SetMetric(m);
    s->Evaluate(pop, reference);
  }
  g_Overlaps = 0;
  for (unsigned threads : { 1u, 2u, 3u, 8u })
  {
    auto pool = itk::ThreadPoolPopulationEvaluator::New();
    pool->SetNumberOfWorkUnits(threads);
    unsigned made = 0;
    pool->SetMetricFactory([&]() {
      ++made;
      return MakeGuardedMetric(5);
    });
    itk::PopulationEvaluator::ValuesType v;
    pool->Evaluate(pop, v);
    EXPECT_EQ(made, threads);
    EXPECT_EQ(pool->GetNumberOfWorkers(), threads);
    EXPECT_EQ(pool->GetNumberOfParameters(), 5u);
    ASSERT_EQ(v.size(), pop.size());
    for (size_t k = 0; k < pop.size(); ++k)
    {
      EXPECT_EQ(v[k], reference[k]) << "threads " << threads << " member " << k;
    }
    // Member k is always computed by clone k mod threads.
    for (unsigned u = 0; u < threads; ++u)
    {
      auto * clone = dynamic_cast<itk::AnalyticCostMetric *>(pool->GetMetricClone(u));
      ASSERT_NE(clone, nullptr);
      EXPECT_EQ(clone->GetNumberOfCalls(), (pop.size() - u + threads - 1) / threads);
    }
    // Fewer members than threads, and a second batch on the same clones.
    pool->Evaluate(MakePopulation(2, 5), v);
    ASSERT_EQ(v.size(), 2u);
    EXPECT_EQ(v[1], reference[1]);
    EXPECT_EQ(pool->GetNumberOfEvaluations(), pop.size() + 2);
  }
  EXPECT_EQ(g_Overlaps.load(), 0); // no metric was ever used by two threads at once
}

TEST(PopulationEvaluator, ErrorsNameTheMemberAndLeaveTheEvaluatorUsable)
{
  auto factory = []() {
    auto m = itk::AnalyticCostMetric::New();
    m->SetCost(
      [](const Params & p) {
        if (p[0] > 2.0)
        {
          throw std::runtime_error("bad pose");
        }
        return Cost(p);
      },
      3);
    return itk::ObjectToObjectMetricBase::Pointer(m.GetPointer());
  };
  auto pool = itk::ThreadPoolPopulationEvaluator::New();
  pool->SetNumberOfWorkUnits(3);
  pool->SetMetricFactory(factory);
  auto                                 pop = MakePopulation(12, 3); // p[0] = 0.37 k: members 6.. exceed 2
  itk::PopulationEvaluator::ValuesType v;
  try
  {
    pool->Evaluate(pop, v);
    FAIL() << "no exception";
  }
  catch (const itk::ExceptionObject & e)
  {
    const std::string what = e.GetDescription();
    EXPECT_NE(what.find("member 6"), std::string::npos) << what; // the first failing member
    EXPECT_NE(what.find("bad pose"), std::string::npos) << what;
  }
  pop.resize(5);
  EXPECT_NO_THROW(pool->Evaluate(pop, v));
  EXPECT_EQ(v[4], Cost(pop[4]));

  auto serial = itk::SerialPopulationEvaluator::New();
  serial->SetMetric(factory());
  pop = MakePopulation(12, 3);
  EXPECT_THROW(serial->Evaluate(pop, v), itk::ExceptionObject);
}

TEST(PopulationEvaluator, BadInputThrows)
{
  auto                                 serial = itk::SerialPopulationEvaluator::New();
  itk::PopulationEvaluator::ValuesType v;
  EXPECT_THROW(serial->Evaluate(MakePopulation(2, 3), v), itk::ExceptionObject); // no metric
  auto m = itk::AnalyticCostMetric::New();
  m->SetCost(&Cost, 3);
  serial->SetMetric(m);
  EXPECT_THROW(serial->Evaluate(MakePopulation(2, 4), v), itk::ExceptionObject); // wrong size
  auto pop = MakePopulation(2, 3);
  pop[1][2] = std::nan("");
  EXPECT_THROW(serial->Evaluate(pop, v), itk::ExceptionObject); // non-finite member

  auto pool = itk::ThreadPoolPopulationEvaluator::New();
  EXPECT_THROW(pool->Evaluate(MakePopulation(2, 3), v), itk::ExceptionObject); // no factory
  pool->SetNumberOfWorkUnits(2);
  pool->SetMetricFactory([]() { return itk::ObjectToObjectMetricBase::Pointer(); });
  EXPECT_THROW(pool->Initialize(), itk::ExceptionObject); // null clone
  itk::ObjectToObjectMetricBase::Pointer same = m.GetPointer();
  pool->SetMetricFactory([same]() { return same; });
  EXPECT_THROW(pool->Initialize(), itk::ExceptionObject); // not a clone
  EXPECT_THROW(pool->GetMetricClone(0), itk::ExceptionObject);
}

TEST(PopulationEvaluator, FactoryFunctionsAndSingleProcessContext)
{
  auto factory = []() {
    auto m = itk::AnalyticCostMetric::New();
    m->SetCost(&Cost, 2);
    return itk::ObjectToObjectMetricBase::Pointer(m.GetPointer());
  };
  auto one = itk::spinereg::MakeLocalPopulationEvaluator(1, factory);
  EXPECT_NE(dynamic_cast<itk::SerialPopulationEvaluator *>(one.GetPointer()), nullptr);
  auto four = itk::spinereg::MakeLocalPopulationEvaluator(4, factory);
  ASSERT_NE(dynamic_cast<itk::ThreadPoolPopulationEvaluator *>(four.GetPointer()), nullptr);
  EXPECT_EQ(four->GetNumberOfWorkers(), 4u);
  EXPECT_THROW(itk::spinereg::MakeLocalPopulationEvaluator(2, {}), itk::ExceptionObject);

  // Not launched by mpirun: a one-process context, the local evaluator is used as is.
  if (!itk::spinereg::MPIContext::IsLaunchedByMPI())
  {
    itk::spinereg::MPIContext ctx(nullptr, nullptr);
    EXPECT_FALSE(ctx.IsInitialized());
    EXPECT_TRUE(ctx.IsMaster());
    EXPECT_EQ(ctx.GetSize(), 1);
    auto e = itk::spinereg::MakePopulationEvaluator(ctx, four);
    EXPECT_EQ(e.GetPointer(), four.GetPointer());
    EXPECT_THROW(itk::spinereg::MPIContext(nullptr, nullptr), itk::ExceptionObject); // one per process
    EXPECT_THROW(ctx.WorkerLoop(four), itk::ExceptionObject);                        // rank 0 is no worker
  }
  // The MPI evaluator without a context refuses to run.
  auto mpi = itk::MPIPopulationEvaluator::New();
  mpi->SetLocalEvaluator(one);
  itk::PopulationEvaluator::ValuesType v;
  EXPECT_THROW(mpi->Evaluate(MakePopulation(2, 2), v), itk::ExceptionObject);
}
