/*=========================================================================
 *
 *  SpineReg: spine CT registration to X-ray and ultrasound, as ITK classes.
 *
 *=========================================================================*/
#ifndef itkThreadPoolPopulationEvaluator_h
#define itkThreadPoolPopulationEvaluator_h

#include "SpineRegOptimizersExport.h"
#include "itkObjectToObjectMetricBase.h"
#include "itkPopulationEvaluator.h"

#include <functional>

namespace itk
{
/** \class ThreadPoolPopulationEvaluator
 * \brief Evaluates the members on N threads, each with its own metric clone.
 *
 * A user factory makes one fully set-up, initialised metric (with its own
 * transform) per work unit, so metrics need not support concurrent
 * SetParameters. Member k goes to work unit k mod N, always, so every member
 * is evaluated by the same code whatever N is: with metrics that are
 * deterministic per call (e.g. a fixed number of internal work units, best
 * 1 since the parallelism is here) the values are bitwise identical for any N.
 *
 * Threads come from a PlatformMultiThreader (fresh threads per batch, not the
 * global pool), so metrics that themselves use ITK's pool cannot deadlock it.
 *
 * \ingroup SpineRegOptimizers
 */
class SpineRegOptimizers_EXPORT ThreadPoolPopulationEvaluator : public PopulationEvaluator
{
public:
  ITK_DISALLOW_COPY_AND_MOVE(ThreadPoolPopulationEvaluator);

  using Self = ThreadPoolPopulationEvaluator;
  using Superclass = PopulationEvaluator;
  using Pointer = SmartPointer<Self>;
  using ConstPointer = SmartPointer<const Self>;
  using MetricType = ObjectToObjectMetricBase;
  /** Makes one independent, initialised metric (own transform, own buffers). */
  using MetricFactoryType = std::function<MetricType::Pointer()>;

  itkNewMacro(Self);
  itkTypeMacro(ThreadPoolPopulationEvaluator, PopulationEvaluator);

  /** The factory; clones are made (serially, in the caller's thread) at the
   * first Evaluate() or Initialize() after it or the work units change.
   * \param factory returns a new metric each call; must not return null. */
  void
  SetMetricFactory(const MetricFactoryType & factory);

  /** Number of threads (and clones); 0 = ITK's global default number of threads.
   * \param n the work units. */
  void
  SetNumberOfWorkUnits(unsigned int n);
  itkGetConstMacro(NumberOfWorkUnits, unsigned int);

  /** Makes the clones now (otherwise done at the first Evaluate()). */
  void
  Initialize();

  /** The clone of work unit i (after Initialize()). \param i work unit. */
  MetricType *
  GetMetricClone(unsigned int i) const;

  void
  Evaluate(const PopulationType & population, ValuesType & values) override;

  unsigned int
  GetNumberOfParameters() const override
  {
    return m_NumberOfParameters;
  }
  unsigned int
  GetNumberOfWorkers() const override;

protected:
  ThreadPoolPopulationEvaluator() = default;
  ~ThreadPoolPopulationEvaluator() override = default;
  void
  PrintSelf(std::ostream & os, Indent indent) const override;

private:
  MetricFactoryType                m_MetricFactory;
  unsigned int                     m_NumberOfWorkUnits{ 0 };
  unsigned int                     m_NumberOfParameters{ 0 };
  std::vector<MetricType::Pointer> m_Clones;
};
} // namespace itk

#endif
