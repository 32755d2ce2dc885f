/*=========================================================================
 *
 *  SpineReg: spine CT registration to X-ray and ultrasound, as ITK classes.
 *
 *=========================================================================*/
#ifndef itkPopulationEvaluator_h
#define itkPopulationEvaluator_h

#include "itkObject.h"
#include "itkObjectFactory.h"
#include "itkOptimizerParameters.h"

#include <cmath>
#include <vector>

namespace itk
{
/** \class PopulationEvaluator
 * \brief Evaluates a batch ("population") of independent parameter vectors.
 *
 * Population optimisers (CMA-ES, best-neighbour search) produce many
 * candidate parameter vectors per iteration whose cost values are independent
 * of each other. A PopulationEvaluator computes them, serially, on threads (one
 * metric clone per thread) or on MPI ranks.
 *
 * Contract for every implementation:
 *  - values.size() == population.size() on return, and values[k] is the cost
 *    (the value to MINIMISE, as ObjectToObjectMetricBase::GetValue() returns
 *    it) at population[k]; parameters are full (unscaled) metric parameters;
 *  - the result is the same for any number of threads or ranks, provided
 *    the metric itself returns the same value for the same parameters (so
 *    clones made for threads or ranks should use a fixed number of internal
 *    work units);
 *  - an exception while evaluating any member is raised from Evaluate() as an
 *    itk::ExceptionObject naming the member (and thread or rank), after every
 *    worker has stopped; the evaluator stays usable afterwards;
 *  - an empty population is valid and gives empty values; members whose size
 *    differs from GetNumberOfParameters() (when that is known, non-zero) are
 *    rejected with an exception.
 *
 * Implementations: SerialPopulationEvaluator (one metric),
 * ThreadPoolPopulationEvaluator (metric clones from a user factory),
 * MPIPopulationEvaluator (rank 0 scatters, every rank evaluates its share).
 *
 * \ingroup SpineRegOptimizers
 */
class PopulationEvaluator : public Object
{
public:
  ITK_DISALLOW_COPY_AND_MOVE(PopulationEvaluator);

  using Self = PopulationEvaluator;
  using Superclass = Object;
  using Pointer = SmartPointer<Self>;
  using ConstPointer = SmartPointer<const Self>;

  itkTypeMacro(PopulationEvaluator, Object);

  /** One member: a full parameter vector of the metric. */
  using ParametersType = OptimizerParameters<double>;
  /** A batch of members. */
  using PopulationType = std::vector<ParametersType>;
  /** Cost values, one per member. */
  using ValuesType = std::vector<double>;

  /** Computes values[k] = f(population[k]) for every k.
   * \param population the members to evaluate (any count, may be empty).
   * \param values resized to population.size() and filled with the costs. */
  virtual void
  Evaluate(const PopulationType & population, ValuesType & values) = 0;

  /** Convenience: the cost at one parameter vector.
   * \param parameters the full parameter vector to evaluate. */
  double
  EvaluateOne(const ParametersType & parameters)
  {
    PopulationType population(1, parameters);
    ValuesType     values;
    this->Evaluate(population, values);
    return values.at(0);
  }

  /** Number of parameters each member must have; 0 when not known. */
  virtual unsigned int
  GetNumberOfParameters() const = 0;

  /** How many members can be evaluated at the same time (threads x ranks);
   * a hint for choosing population sizes and for reports. */
  virtual unsigned int
  GetNumberOfWorkers() const
  {
    return 1;
  }

  /** Total number of member evaluations done by this evaluator so far. */
  itkGetConstMacro(NumberOfEvaluations, SizeValueType);

protected:
  PopulationEvaluator() = default;
  ~PopulationEvaluator() override = default;

  void
  PrintSelf(std::ostream & os, Indent indent) const override
  {
    Superclass::PrintSelf(os, indent);
    os << indent << "NumberOfParameters: " << this->GetNumberOfParameters() << std::endl;
    os << indent << "NumberOfWorkers: " << this->GetNumberOfWorkers() << std::endl;
    os << indent << "NumberOfEvaluations: " << m_NumberOfEvaluations << std::endl;
  }

  /** Implementations add the members they evaluated. */
  void
  AddEvaluations(SizeValueType n)
  {
    m_NumberOfEvaluations += n;
  }

  /** Throws unless every member has GetNumberOfParameters() entries (when
   * that is non-zero) and finite values.
   * \param population the batch to check. */
  void
  CheckPopulation(const PopulationType & population) const
  {
    const unsigned int n = this->GetNumberOfParameters();
    for (size_t k = 0; k < population.size(); ++k)
    {
      if (n != 0 && population[k].GetSize() != n)
      {
        itkExceptionMacro("Population member " << k << " has " << population[k].GetSize()
                                               << " parameters; the metric has " << n);
      }
      for (unsigned int i = 0; i < population[k].GetSize(); ++i)
      {
        if (!std::isfinite(population[k][i]))
        {
          itkExceptionMacro("Population member " << k << " has a non-finite parameter " << i);
        }
      }
    }
  }

private:
  SizeValueType m_NumberOfEvaluations{ 0 };
};
} // namespace itk

#endif
