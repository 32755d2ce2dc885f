/*=========================================================================
 *
 *  SpineReg: spine CT registration to X-ray and ultrasound, as ITK classes.
 *
 *=========================================================================*/
#include "itkSpineRegMPIContext.h"
#include "itkSerialPopulationEvaluator.h"

#include <chrono>
#include <cstdint>
#include <cstdlib>
#include <sstream>

#if defined(SPINEREG_HAS_MPI)
#  include <mpi.h>
#endif

namespace itk
{
namespace spinereg
{
namespace
{
// Header of a batch: command, number of members, number of parameters.
enum : std::int64_t
{
  kCommandStop = 0,
  kCommandEvaluate = 1
};

MPIContext * g_Context = nullptr;

#if defined(SPINEREG_HAS_MPI)
/** This rank's share (members k with k mod size == rank) of a batch:
 * evaluates it, returns the values in member order and an error text. */
void
EvaluateShare(const PopulationEvaluator::PopulationType & population,
              int                                         rank,
              int                                         size,
              PopulationEvaluator *                       local,
              const std::string &                         setupError,
              std::vector<double> &                       mine,
              std::string &                               error)
{
  PopulationEvaluator::PopulationType share;
  for (size_t k = rank; k < population.size(); k += size)
  {
    share.push_back(population[k]);
  }
  mine.assign(share.size(), 0.0);
  error.clear();
  if (share.empty())
  {
    return;
  }
  try
  {
    if (local == nullptr)
    {
      throw std::runtime_error(setupError.empty() ? std::string("this rank has no evaluator") : setupError);
    }
    local->Evaluate(share, mine);
    if (mine.size() != share.size())
    {
      throw std::runtime_error("the local evaluator returned the wrong number of values");
    }
  }
  catch (const ExceptionObject & e)
  {
    error = e.GetDescription();
  }
  catch (const std::exception & e)
  {
    error = e.what();
  }
  catch (...)
  {
    error = "unknown exception";
  }
  if (error.empty())
  {
    return;
  }
  // Name the first failing member by its index in the whole population: the
  // share's members are re-evaluated one at a time (only on this error path).
  if (local != nullptr)
  {
    for (size_t j = 0; j < share.size(); ++j)
    {
      try
      {
        local->EvaluateOne(share[j]);
      }
      catch (const ExceptionObject & e)
      {
        std::ostringstream os;
        os << "member " << (rank + j * size) << ": " << e.GetDescription();
        error = os.str();
        break;
      }
      catch (const std::exception & e)
      {
        std::ostringstream os;
        os << "member " << (rank + j * size) << ": " << e.what();
        error = os.str();
        break;
      }
    }
  }
  mine.assign(share.size(), 0.0);
}

/** Collective part of one batch, run by every rank after the header. Returns
 * (on rank 0) the values in member order and the per-rank error texts. */
void
RunBatch(std::int64_t                          count,
         std::int64_t                          nparams,
         int                                   rank,
         int                                   size,
         PopulationEvaluator::PopulationType & population,
         PopulationEvaluator *                 local,
         const std::string &                   setupError,
         std::vector<double> &                 values,
         std::vector<std::string> &            errors)
{
  std::vector<double> flat(static_cast<size_t>(count * nparams));
  if (rank == 0)
  {
    for (std::int64_t k = 0; k < count; ++k)
    {
      for (std::int64_t i = 0; i < nparams; ++i)
      {
        flat[k * nparams + i] = population[k][i];
      }
    }
  }
  if (!flat.empty())
  {
    MPI_Bcast(flat.data(), static_cast<int>(flat.size()), MPI_DOUBLE, 0, MPI_COMM_WORLD);
  }
  if (rank != 0)
  {
    population.assign(count, PopulationEvaluator::ParametersType(static_cast<unsigned int>(nparams)));
    for (std::int64_t k = 0; k < count; ++k)
    {
      for (std::int64_t i = 0; i < nparams; ++i)
      {
        population[k][i] = flat[k * nparams + i];
      }
    }
  }
  std::vector<double> mine;
  std::string         error;
  EvaluateShare(population, rank, size, local, setupError, mine, error);

  // Values: rank r sends its share; rank 0 places member k = r + j * size.
  std::vector<int> counts(size), displs(size);
  for (int r = 0; r < size; ++r)
  {
    counts[r] = static_cast<int>(count > r ? (count - r + size - 1) / size : 0);
    displs[r] = r == 0 ? 0 : displs[r - 1] + counts[r - 1];
  }
  std::vector<double> gathered(rank == 0 ? static_cast<size_t>(count) : 0u);
  MPI_Gatherv(mine.data(),
              static_cast<int>(mine.size()),
              MPI_DOUBLE,
              gathered.data(),
              counts.data(),
              displs.data(),
              MPI_DOUBLE,
              0,
              MPI_COMM_WORLD);
  // Error texts.
  int              len = static_cast<int>(error.size());
  std::vector<int> lens(size, 0);
  MPI_Gather(&len, 1, MPI_INT, lens.data(), 1, MPI_INT, 0, MPI_COMM_WORLD);
  std::vector<int> edispl(size, 0);
  int              total = 0;
  for (int r = 0; r < size; ++r)
  {
    edispl[r] = total;
    total += lens[r];
  }
  std::vector<char> text(rank == 0 ? static_cast<size_t>(total) + 1 : 1u);
  MPI_Gatherv(error.data(), len, MPI_CHAR, text.data(), lens.data(), edispl.data(), MPI_CHAR, 0, MPI_COMM_WORLD);
  if (rank == 0)
  {
    values.assign(static_cast<size_t>(count), 0.0);
    for (int r = 0; r < size; ++r)
    {
      for (int j = 0; j < counts[r]; ++j)
      {
        values[static_cast<size_t>(r) + static_cast<size_t>(j) * size] = gathered[displs[r] + j];
      }
    }
    errors.assign(size, std::string());
    for (int r = 0; r < size; ++r)
    {
      errors[r].assign(text.data() + edispl[r], lens[r]);
    }
  }
}
#endif
} // namespace

bool
MPIContext::IsMPIAvailable()
{
#if defined(SPINEREG_HAS_MPI)
  return true;
#else
  return false;
#endif
}

bool
MPIContext::IsLaunchedByMPI()
{
  return std::getenv("OMPI_COMM_WORLD_SIZE") != nullptr || std::getenv("PMI_SIZE") != nullptr ||
         std::getenv("PMIX_RANK") != nullptr;
}

MPIContext::MPIContext(int * argc, char *** argv, bool forceInitialize)
{
  if (g_Context != nullptr)
  {
    itkGenericExceptionMacro("Only one spinereg::MPIContext may exist per process");
  }
#if defined(SPINEREG_HAS_MPI)
  if (forceInitialize || IsLaunchedByMPI())
  {
    int already = 0;
    MPI_Initialized(&already);
    if (already)
    {
      itkGenericExceptionMacro("MPI was initialised before spinereg::MPIContext");
    }
    if (MPI_Init(argc, argv) != MPI_SUCCESS)
    {
      itkGenericExceptionMacro("MPI_Init failed");
    }
    m_Initialized = true;
    MPI_Comm_rank(MPI_COMM_WORLD, &m_Rank);
    MPI_Comm_size(MPI_COMM_WORLD, &m_Size);
    // Errors come back as return codes; we check the collective ones.
    MPI_Comm_set_errhandler(MPI_COMM_WORLD, MPI_ERRORS_ARE_FATAL);
  }
#else
  (void)argc;
  (void)argv;
  (void)forceInitialize;
#endif
  g_Context = this;
}

MPIContext::~MPIContext()
{
#if defined(SPINEREG_HAS_MPI)
  if (m_Initialized)
  {
    if (m_Rank == 0)
    {
      this->Shutdown();
    }
    MPI_Finalize();
  }
#endif
  g_Context = nullptr;
}

void
MPIContext::Shutdown()
{
#if defined(SPINEREG_HAS_MPI)
  if (!m_Initialized || m_Rank != 0 || m_ShutDown)
  {
    return;
  }
  m_ShutDown = true;
  if (m_Size > 1)
  {
    std::int64_t header[3] = { kCommandStop, 0, 0 };
    MPI_Bcast(header, 3, MPI_INT64_T, 0, MPI_COMM_WORLD);
  }
#endif
}

int
MPIContext::WorkerLoop(PopulationEvaluator * local, const std::string & setupError)
{
  if (m_Rank == 0)
  {
    itkGenericExceptionMacro("MPIContext::WorkerLoop() is for ranks other than 0");
  }
#if defined(SPINEREG_HAS_MPI)
  PopulationEvaluator::PopulationType population;
  std::vector<double>                 unused;
  std::vector<std::string>            unusedErrors;
  for (;;)
  {
    std::int64_t header[3] = { 0, 0, 0 };
    MPI_Bcast(header, 3, MPI_INT64_T, 0, MPI_COMM_WORLD);
    if (header[0] == kCommandStop)
    {
      return 0;
    }
    RunBatch(header[1], header[2], m_Rank, m_Size, population, local, setupError, unused, unusedErrors);
  }
#else
  (void)local;
  (void)setupError;
  return 0;
#endif
}

void
MPIContext::EvaluateDistributed(const PopulationEvaluator::PopulationType & population,
                                PopulationEvaluator *                       local,
                                PopulationEvaluator::ValuesType &           values)
{
  if (m_Rank != 0)
  {
    itkGenericExceptionMacro("MPI population batches are run from rank 0 only");
  }
  if (local == nullptr)
  {
    itkGenericExceptionMacro("Rank 0 has no local population evaluator");
  }
#if defined(SPINEREG_HAS_MPI)
  if (!m_Initialized || m_Size == 1)
  {
    local->Evaluate(population, values);
    return;
  }
  if (m_ShutDown)
  {
    itkGenericExceptionMacro("The MPI workers were already shut down");
  }
  const std::int64_t nparams = population.empty() ? 0 : static_cast<std::int64_t>(population[0].GetSize());
  for (const auto & p : population)
  {
    if (static_cast<std::int64_t>(p.GetSize()) != nparams)
    {
      itkGenericExceptionMacro("Population members differ in size");
    }
  }
  std::int64_t header[3] = { kCommandEvaluate, static_cast<std::int64_t>(population.size()), nparams };
  MPI_Bcast(header, 3, MPI_INT64_T, 0, MPI_COMM_WORLD);
  PopulationEvaluator::PopulationType copy = population;
  std::vector<std::string>            errors;
  RunBatch(header[1], header[2], 0, m_Size, copy, local, std::string(), values, errors);
  std::ostringstream os;
  bool               failed = false;
  for (int r = 0; r < m_Size; ++r)
  {
    if (!errors[r].empty())
    {
      os << (failed ? "; " : "") << "rank " << r << ": " << errors[r];
      failed = true;
    }
  }
  if (failed)
  {
    itkGenericExceptionMacro("MPI population evaluation failed (" << os.str() << ")");
  }
#else
  (void)values;
  itkGenericExceptionMacro("SpineReg was built without MPI");
#endif
}

PopulationEvaluator::Pointer
MakeLocalPopulationEvaluator(unsigned int threads, const ThreadPoolPopulationEvaluator::MetricFactoryType & factory)
{
  if (!factory)
  {
    itkGenericExceptionMacro("No metric factory");
  }
  if (threads == 1)
  {
    auto                              serial = SerialPopulationEvaluator::New();
    ObjectToObjectMetricBase::Pointer metric = factory();
    if (metric.IsNull())
    {
      itkGenericExceptionMacro("The metric factory returned no metric");
    }
    serial->SetMetric(metric);
    return serial.GetPointer();
  }
  auto pool = ThreadPoolPopulationEvaluator::New();
  pool->SetMetricFactory(factory);
  pool->SetNumberOfWorkUnits(threads);
  pool->Initialize();
  return pool.GetPointer();
}

PopulationEvaluator::Pointer
MakePopulationEvaluator(MPIContext & context, PopulationEvaluator * local)
{
  if (local == nullptr)
  {
    itkGenericExceptionMacro("No local population evaluator");
  }
  if (context.GetSize() > 1 && context.IsMaster())
  {
    auto mpi = MPIPopulationEvaluator::New();
    mpi->SetLocalEvaluator(local);
    mpi->SetContext(&context);
    return mpi.GetPointer();
  }
  return local;
}
} // namespace spinereg

// ---------------------------------------------------------------- MPIPopulationEvaluator

void
MPIPopulationEvaluator::Evaluate(const PopulationType & population, ValuesType & values)
{
  if (m_Context == nullptr)
  {
    itkExceptionMacro("No MPI context set");
  }
  if (m_LocalEvaluator.IsNull())
  {
    itkExceptionMacro("No local evaluator set");
  }
  if (!spinereg::MPIContext::IsMPIAvailable())
  {
    itkExceptionMacro("SpineReg was built without MPI; MPIPopulationEvaluator cannot run");
  }
  this->CheckPopulation(population);
  m_Context->EvaluateDistributed(population, m_LocalEvaluator, values);
  this->AddEvaluations(population.size());
}

unsigned int
MPIPopulationEvaluator::GetNumberOfWorkers() const
{
  const unsigned int local = m_LocalEvaluator ? m_LocalEvaluator->GetNumberOfWorkers() : 1u;
  const unsigned int ranks = m_Context ? static_cast<unsigned int>(m_Context->GetSize()) : 1u;
  return local * ranks;
}

void
MPIPopulationEvaluator::PrintSelf(std::ostream & os, Indent indent) const
{
  Superclass::PrintSelf(os, indent);
  os << indent << "Ranks: " << (m_Context ? m_Context->GetSize() : 0) << std::endl;
  os << indent << "LocalEvaluator: " << m_LocalEvaluator.GetPointer() << std::endl;
}
} // namespace itk
