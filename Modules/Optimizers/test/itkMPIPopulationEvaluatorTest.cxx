/*=========================================================================
 *
 *  SpineReg: MPI population evaluation, run by CTest under
 *  `mpirun --oversubscribe -np K` (see test/CMakeLists.txt).
 *
 *  Modes (argv[1]):
 *   equal        distributed values and a whole CMA-ES run equal the serial
 *                ones bitwise; a member failing on rank 1 is reported with
 *                its rank and message, then the evaluator works again;
 *   setupfail    rank 1 cannot build its pipeline and serves errors: rank 0
 *                gets that message, and every rank exits cleanly;
 *   masterfail   rank 0 fails before any batch: the workers are released by
 *                its MPIContext's destructor (no hang).
 *  Every rank returns 0 on success; CTest's timeout catches a hang.
 *
 *=========================================================================*/
#include "itkCMAEvolutionStrategyOptimizerv4.h"
#include "itkSerialPopulationEvaluator.h"
#include "itkSpineRegAnalyticCostMetric.h"
#include "itkSpineRegMPIContext.h"

#include <cmath>
#include <cstdlib>
#include <iostream>
#include <string>

namespace
{
using Params = itk::PopulationEvaluator::ParametersType;
int g_Rank = 0;

double
Cost(const Params & p)
{
  if (p[0] == 1234.5 && g_Rank == 1)
  {
    throw std::runtime_error("simulated failure on this rank");
  }
  double f = 0.0;
  for (unsigned i = 0; i + 1 < p.GetSize(); ++i)
  {
    f += 100.0 * std::pow(p[i] * p[i] - p[i + 1], 2) + std::pow(p[i] - 1.0, 2);
  }
  return f;
}

itk::ObjectToObjectMetricBase::Pointer
MakeMetric()
{
  auto m = itk::AnalyticCostMetric::New();
  m->SetCost(&Cost, 5);
  return m.GetPointer();
}

#define CHECK(cond)                                                                                                    \
  if (!(cond))                                                                                                         \
  {                                                                                                                    \
    std::cerr << "rank " << g_Rank << ": check failed at line " << __LINE__ << ": " #cond << std::endl;                \
    return EXIT_FAILURE;                                                                                               \
  }

itk::CMAEvolutionStrategyOptimizerv4::Pointer
MakeOptimizer(itk::ObjectToObjectMetricBase * metric, itk::PopulationEvaluator * evaluator)
{
  auto opt = itk::CMAEvolutionStrategyOptimizerv4::New();
  opt->SetMetric(metric);
  opt->SetPopulationEvaluator(evaluator);
  opt->SetInitialSigma(0.5);
  opt->SetSeed(7);
  opt->SetMaximumNumberOfEvaluations(3000);
  return opt;
}

int
Master(itk::spinereg::MPIContext & mpi, itk::PopulationEvaluator * local)
{
  itk::PopulationEvaluator::Pointer evaluator = itk::spinereg::MakePopulationEvaluator(mpi, local);
  CHECK(dynamic_cast<itk::MPIPopulationEvaluator *>(evaluator.GetPointer()) != nullptr);
  CHECK(evaluator->GetNumberOfWorkers() == static_cast<unsigned>(mpi.GetSize()) * local->GetNumberOfWorkers());
  CHECK(evaluator->GetNumberOfParameters() == 5u);

  // 1. One batch (more members than ranks, not a multiple): same values.
  itk::PopulationEvaluator::PopulationType pop(17, Params(5));
  for (unsigned k = 0; k < pop.size(); ++k)
  {
    for (unsigned i = 0; i < 5; ++i)
    {
      pop[k][i] = 0.1 * k - 0.3 * i + 0.01 * k * i;
    }
  }
  itk::PopulationEvaluator::ValuesType distributed, serial;
  evaluator->Evaluate(pop, distributed);
  local->Evaluate(pop, serial);
  CHECK(distributed.size() == serial.size());
  for (size_t k = 0; k < pop.size(); ++k)
  {
    CHECK(distributed[k] == serial[k]);
  }
  // Fewer members than ranks, and none.
  pop.resize(1);
  evaluator->Evaluate(pop, distributed);
  CHECK(distributed.size() == 1 && distributed[0] == serial[0]);
  evaluator->Evaluate({}, distributed);
  CHECK(distributed.empty());

  // 2. A whole CMA-ES run: identical to the serial run.
  auto m1 = MakeMetric();
  auto m2 = MakeMetric();
  auto serialEval = itk::SerialPopulationEvaluator::New();
  serialEval->SetMetric(m1);
  auto a = MakeOptimizer(m1, serialEval);
  a->StartOptimization();
  auto b = MakeOptimizer(m2, evaluator);
  b->StartOptimization();
  std::cout << "serial: " << a->GetBestValue() << " after " << a->GetNumberOfEvaluations() << " evaluations; MPI ("
            << mpi.GetSize() << " ranks): " << b->GetBestValue() << " after " << b->GetNumberOfEvaluations()
            << std::endl;
  CHECK(a->GetBestValue() == b->GetBestValue());
  CHECK(a->GetBestPosition() == b->GetBestPosition());
  CHECK(a->GetNumberOfEvaluations() == b->GetNumberOfEvaluations());
  CHECK(a->GetBestValue() < 1e-3);

  // 3. A member failing on rank 1 only: a clear error on rank 0, no hang.
  pop.assign(4, Params(5, 0.5));
  pop[1][0] = 1234.5; // member 1 goes to rank 1
  bool caught = false;
  try
  {
    evaluator->Evaluate(pop, distributed);
  }
  catch (const itk::ExceptionObject & e)
  {
    const std::string what = e.GetDescription();
    std::cout << "expected error: " << what << std::endl;
    caught = what.find("rank 1: member 1") != std::string::npos && what.find("simulated failure") != std::string::npos;
  }
  CHECK(caught);
  pop[1][0] = 0.5;
  evaluator->Evaluate(pop, distributed);
  CHECK(distributed[1] == Cost(pop[1]));
  return EXIT_SUCCESS;
}
} // namespace

int
main(int argc, char * argv[])
{
  const std::string mode = argc > 1 ? argv[1] : "equal";
  try
  {
    itk::spinereg::MPIContext mpi(&argc, &argv, true);
    g_Rank = mpi.GetRank();
    if (mpi.GetSize() < 2)
    {
      std::cerr << "This test needs at least 2 MPI ranks (run it with mpirun -np 2)" << std::endl;
      return EXIT_FAILURE;
    }
    if (mode == "masterfail" && mpi.IsMaster())
    {
      try
      {
        throw std::runtime_error("rank 0 could not read its input");
      }
      catch (const std::exception & e)
      {
        std::cout << "rank 0 failed as planned (" << e.what() << "); workers must be released" << std::endl;
        return EXIT_SUCCESS; // ~MPIContext releases the workers
      }
    }
    itk::PopulationEvaluator::Pointer local = itk::spinereg::MakeLocalPopulationEvaluator(2, &MakeMetric);
    if (!mpi.IsMaster())
    {
      if (mode == "setupfail" && mpi.GetRank() == 1)
      {
        return mpi.WorkerLoop(nullptr, "rank 1 could not read the CT volume");
      }
      return mpi.WorkerLoop(local);
    }
    if (mode == "setupfail")
    {
      itk::PopulationEvaluator::Pointer        evaluator = itk::spinereg::MakePopulationEvaluator(mpi, local);
      itk::PopulationEvaluator::PopulationType pop(4, Params(5, 0.5));
      itk::PopulationEvaluator::ValuesType     values;
      try
      {
        evaluator->Evaluate(pop, values);
      }
      catch (const itk::ExceptionObject & e)
      {
        const std::string what = e.GetDescription();
        std::cout << "expected error: " << what << std::endl;
        return what.find("rank 1: rank 1 could not read the CT volume") != std::string::npos ? EXIT_SUCCESS
                                                                                             : EXIT_FAILURE;
      }
      std::cerr << "no error from the failed rank" << std::endl;
      return EXIT_FAILURE;
    }
    return Master(mpi, local);
  }
  catch (const std::exception & e)
  {
    std::cerr << "rank " << g_Rank << ": unexpected exception: " << e.what() << std::endl;
    return EXIT_FAILURE;
  }
}
