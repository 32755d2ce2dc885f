/*=========================================================================
 *
 *  SpineReg: spine CT registration to X-ray and ultrasound, as ITK classes.
 *
 *=========================================================================*/
#ifndef itkMPIPopulationEvaluator_h
#define itkMPIPopulationEvaluator_h

#include "SpineRegOptimizersExport.h"
#include "itkPopulationEvaluator.h"

namespace itk
{
namespace spinereg
{
class MPIContext;
}

/** \class MPIPopulationEvaluator
 * \brief Evaluates the members on MPI ranks; used on rank 0 (the master).
 *
 * Every rank builds the same pipeline. Rank 0 runs the optimiser with this
 * evaluator; every other rank sits in spinereg::MPIContext::WorkerLoop().
 * For each batch rank 0 broadcasts the whole population, rank r evaluates
 * the members k with k mod size == r with its own local evaluator (serial or
 * threads), and rank 0 gathers the values in member order: the result does
 * not depend on the number of ranks. An exception on any rank is sent back;
 * rank 0 then throws one itk::ExceptionObject naming the rank, the member and
 * the message, after the batch is complete, so no rank hangs. Workers leave
 * their loop when rank 0 calls MPIContext::Shutdown() (or its destructor).
 *
 * Built with MPI (SPINEREG_HAS_MPI, see MPIContext::IsMPIAvailable()); without
 * it Evaluate() throws. Communication: one MPI_Bcast of a 3-integer header,
 * one of the population, MPI_Gatherv of the values and of error texts.
 *
 * \ingroup SpineRegOptimizers
 */
class SpineRegOptimizers_EXPORT MPIPopulationEvaluator : public PopulationEvaluator
{
public:
  ITK_DISALLOW_COPY_AND_MOVE(MPIPopulationEvaluator);

  using Self = MPIPopulationEvaluator;
  using Superclass = PopulationEvaluator;
  using Pointer = SmartPointer<Self>;
  using ConstPointer = SmartPointer<const Self>;

  itkNewMacro(Self);
  itkTypeMacro(MPIPopulationEvaluator, PopulationEvaluator);

  /** Rank 0's own share is evaluated by this (serial or thread pool). */
  itkSetObjectMacro(LocalEvaluator, PopulationEvaluator);
  itkGetModifiableObjectMacro(LocalEvaluator, PopulationEvaluator);

  /** The initialised context of this process (must be the master and outlive
   * the evaluator). \param context the context. */
  void
  SetContext(spinereg::MPIContext * context)
  {
    m_Context = context;
    this->Modified();
  }

  void
  Evaluate(const PopulationType & population, ValuesType & values) override;

  unsigned int
  GetNumberOfParameters() const override
  {
    return m_LocalEvaluator ? m_LocalEvaluator->GetNumberOfParameters() : 0u;
  }
  /** Ranks times rank 0's local workers. */
  unsigned int
  GetNumberOfWorkers() const override;

protected:
  MPIPopulationEvaluator() = default;
  ~MPIPopulationEvaluator() override = default;
  void
  PrintSelf(std::ostream & os, Indent indent) const override;

private:
  PopulationEvaluator::Pointer m_LocalEvaluator;
  spinereg::MPIContext *       m_Context{ nullptr };
};
} // namespace itk

#endif
