/*=========================================================================
 *
 *  SpineReg: spine CT registration to X-ray and ultrasound, as ITK classes.
 *
 *=========================================================================*/
#ifndef itkSpineRegMPIContext_h
#define itkSpineRegMPIContext_h

#include "SpineRegOptimizersExport.h"
#include "itkMPIPopulationEvaluator.h"
#include "itkThreadPoolPopulationEvaluator.h"

#include <string>

namespace itk
{
namespace spinereg
{
/** \brief RAII owner of MPI for one process (at most one per process).
 *
 * How a program runs under `mpirun -np K prog ...`:
 * \code
 *   int main(int argc, char * argv[])
 *   {
 *     itk::spinereg::MPIContext mpi(&argc, &argv); // MPI_Init when launched by mpirun
 *     // ... every rank parses the same arguments and builds the same pipeline ...
 *     auto factory = [&]() { return MakeMyMetric(...); };  // one independent metric
 *     auto local = itk::spinereg::MakeLocalPopulationEvaluator(threads, factory);
 *     if (!mpi.IsMaster())
 *       return mpi.WorkerLoop(local);                 // serve rank 0 until it shuts down
 *     auto evaluator = itk::spinereg::MakePopulationEvaluator(mpi, local);
 *     optimizer->SetPopulationEvaluator(evaluator);
 *     // ... run, write outputs (rank 0 only) ...
 *     return EXIT_SUCCESS;
 *   } // ~MPIContext: rank 0 tells the workers to stop, every rank calls MPI_Finalize
 * \endcode
 * If a worker cannot build its pipeline, it calls WorkerLoop(nullptr, what):
 * every batch then fails on rank 0 with that message (no hang). If rank 0
 * fails before optimising, its destructor (during stack unwinding too) still
 * releases the workers. MPI is initialised only when the process was started
 * by an MPI launcher (OMPI_COMM_WORLD_SIZE, PMI_SIZE or PMIX_RANK in the
 * environment) or when forceInitialize is true, so a plain `spinereg ...`
 * never touches MPI. Without MPI support compiled in, this is a one-process
 * context (rank 0 of 1).
 *
 * \ingroup SpineRegOptimizers
 */
class SpineRegOptimizers_EXPORT MPIContext
{
public:
  /** \param argc,argv main()'s arguments (may be null).
   * \param forceInitialize initialise MPI even without a launcher. */
  MPIContext(int * argc, char *** argv, bool forceInitialize = false);
  ~MPIContext();
  MPIContext(const MPIContext &) = delete;
  MPIContext &
  operator=(const MPIContext &) = delete;

  /** Compiled with MPI support. */
  static bool
  IsMPIAvailable();
  /** True when this process was started by an MPI launcher. */
  static bool
  IsLaunchedByMPI();

  /** MPI initialised by this object. */
  bool
  IsInitialized() const
  {
    return m_Initialized;
  }
  int
  GetRank() const
  {
    return m_Rank;
  }
  int
  GetSize() const
  {
    return m_Size;
  }
  bool
  IsMaster() const
  {
    return m_Rank == 0;
  }

  /** On a worker rank: evaluate rank 0's batches until it shuts down.
   * \param local evaluates this rank's share; null means the setup failed.
   * \param setupError the message sent back for every batch when local is null.
   * \return 0 after a clean shutdown. */
  int
  WorkerLoop(PopulationEvaluator * local, const std::string & setupError = std::string());

  /** On rank 0: release the workers from WorkerLoop (idempotent). */
  void
  Shutdown();

  /** Used by MPIPopulationEvaluator (rank 0): one batch over all ranks.
   * \param population the batch. \param local rank 0's evaluator for its share.
   * \param values filled in member order. */
  void
  EvaluateDistributed(const PopulationEvaluator::PopulationType & population,
                      PopulationEvaluator *                       local,
                      PopulationEvaluator::ValuesType &           values);

private:
  bool m_Initialized{ false };
  bool m_ShutDown{ false };
  int  m_Rank{ 0 };
  int  m_Size{ 1 };
};

/** A serial evaluator (threads <= 1) on one metric from the factory, or a
 * thread pool of `threads` clones.
 * \param threads number of threads (0 = ITK's default).
 * \param factory makes one independent initialised metric. */
SpineRegOptimizers_EXPORT PopulationEvaluator::Pointer
MakeLocalPopulationEvaluator(unsigned int threads, const ThreadPoolPopulationEvaluator::MetricFactoryType & factory);

/** On rank 0 of a context of several ranks: an MPIPopulationEvaluator whose
 * own share is done by local; otherwise local itself.
 * \param context this process's context. \param local this rank's evaluator. */
SpineRegOptimizers_EXPORT PopulationEvaluator::Pointer
                          MakePopulationEvaluator(MPIContext & context, PopulationEvaluator * local);
} // namespace spinereg
} // namespace itk

#endif
