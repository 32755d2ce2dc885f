/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkBestNeighborOptimizerv4_h
#define itkBestNeighborOptimizerv4_h

#include "SpineRegOptimizersExport.h"
#include "itkObjectToObjectOptimizerBase.h"
#include "itkPopulationEvaluator.h"

#include <functional>
#include <vector>

namespace itk
{
/** \class BestNeighborOptimizerv4
 * \brief Best-neighbour search (Wein et al. 2005): from the current position
 * evaluate the 2n neighbours at +-step along each parameter (or along the
 * SearchDirections), move to the best
 * one if it improves the value, otherwise multiply the step by
 * StepReductionFactor (0.5: step halving); stop when the step falls below
 * MinimumStepLength, when MaximumNumberOfEvaluations is reached or after
 * MaximumNumberOfIterations moves.
 *
 * Steps are in scaled units: parameter k moves by step / Scales[k] (ITK's
 * convention: a larger scale means a smaller move; with Scales (1/0.0174, ...,
 * 1, 1, 1) for an Euler3D transform a step of 1 is one degree or one mm).
 *
 * The 2n neighbour values of one iteration are independent. They are
 * computed in one batch: through SetPopulationEvaluator() (serial, thread
 * pool, MPI ranks, or a metric's own, e.g. VolumeGradientPopulationEvaluator),
 * else through SetBatchEvaluator() (any callable), else serially through the
 * metric. Ties go to the lowest neighbour index, so the path is the same for
 * any number of threads.
 *
 * The metric's value is MINIMISED.
 *
 * \ingroup SpineRegOptimizers
 */
class SpineRegOptimizers_EXPORT BestNeighborOptimizerv4 : public ObjectToObjectOptimizerBaseTemplate<double>
{
public:
  ITK_DISALLOW_COPY_AND_MOVE(BestNeighborOptimizerv4);

  using Self = BestNeighborOptimizerv4;
  using Superclass = ObjectToObjectOptimizerBaseTemplate<double>;
  using Pointer = SmartPointer<Self>;
  using ConstPointer = SmartPointer<const Self>;
  itkNewMacro(Self);
  itkTypeMacro(BestNeighborOptimizerv4, ObjectToObjectOptimizerBaseTemplate);

  using ParametersType = Superclass::ParametersType;
  using MeasureType = Superclass::MeasureType;
  using PopulationType = std::vector<ParametersType>;
  using ValuesType = std::vector<double>;
  /** Computes values[k] = metric value at population[k] (full parameters). */
  using BatchEvaluatorType = std::function<void(const PopulationType &, ValuesType &)>;

  enum class StopConditionEnum
  {
    NotStarted,
    MinimumStepReached,
    MaximumEvaluationsReached,
    MaximumIterationsReached,
    StopRequested
  };

  /** Initial step in scaled units (> 0). */
  itkSetMacro(InitialStepLength, double);
  itkGetConstMacro(InitialStepLength, double);
  /** Stop when the step is below this (scaled units, > 0). */
  itkSetMacro(MinimumStepLength, double);
  itkGetConstMacro(MinimumStepLength, double);
  /** Step multiplier when no neighbour improves, in (0, 1). */
  itkSetMacro(StepReductionFactor, double);
  itkGetConstMacro(StepReductionFactor, double);
  /** Evaluation budget (including the initial one). */
  itkSetMacro(MaximumNumberOfEvaluations, SizeValueType);
  itkGetConstMacro(MaximumNumberOfEvaluations, SizeValueType);
  /** Maximum number of iterations (batches). */
  itkSetMacro(MaximumNumberOfIterations, SizeValueType);
  itkGetConstMacro(MaximumNumberOfIterations, SizeValueType);

  /** Pattern moves (off by default): after two successful moves in a row
   * (positions a, then b, then x), also try x + (x - a), the direction of the
   * last two moves (a diagonal of two parameters, or one parameter at twice
   * the step), and while that improves keep going along it with the length
   * doubled; one extra evaluation per attempt. A best-neighbour search that
   * moves one parameter at a time crawls along a valley diagonal to the
   * parameter axes; these moves follow the valley. The doubling stops at a
   * move of 64 InitialStepLength (scaled units). The path stays the same
   * for any number of threads. */
  itkSetMacro(PatternMoves, bool);
  itkGetConstMacro(PatternMoves, bool);
  itkBooleanMacro(PatternMoves);

  /** Search directions (empty, the default: the n parameter axes): the 2m
   * neighbours are x +- step D_k / Scales (entry-wise) for the m given
   * directions D_k, each of n entries in scaled units, normalised to unit
   * length when the search starts. Directions that span a subspace keep the
   * search in the affine subspace through the start (e.g. a rigid pose whose
   * translation along one X-ray view's rays is held); pattern moves follow
   * the moves made, so they stay in it too. StartOptimization() throws for a
   * direction of the wrong size, a zero or a non-finite one. */
  void
  SetSearchDirections(const std::vector<ParametersType> & directions)
  {
    m_SearchDirections = directions;
    this->Modified();
  }
  const std::vector<ParametersType> &
  GetSearchDirections() const
  {
    return m_SearchDirections;
  }

  /** Optional population evaluator (takes precedence over the batch evaluator). */
  itkSetObjectMacro(PopulationEvaluator, PopulationEvaluator);
  itkGetModifiableObjectMacro(PopulationEvaluator, PopulationEvaluator);

  /** Optional batch evaluator (see the class documentation). */
  void
  SetBatchEvaluator(const BatchEvaluatorType & evaluator)
  {
    m_BatchEvaluator = evaluator;
    this->Modified();
  }

  itkGetConstMacro(CurrentStepLength, double);
  itkGetConstMacro(NumberOfEvaluations, SizeValueType);
  itkGetConstMacro(CurrentIteration, SizeValueType);
  itkGetConstMacro(InitialValue, MeasureType);
  itkGetConstMacro(StopCondition, StopConditionEnum);

  /** Ends the run after the current batch (e.g. from an observer). */
  void
  StopOptimization()
  {
    m_Stop = true;
  }

  void
  StartOptimization(bool doOnlyInitialization = false) override;

  const StopConditionReturnStringType
  GetStopConditionDescription() const override;

protected:
  BestNeighborOptimizerv4();
  ~BestNeighborOptimizerv4() override = default;
  void
  PrintSelf(std::ostream & os, Indent indent) const override;

private:
  void
  EvaluateBatch(const PopulationType & population, ValuesType & values);

  double                       m_InitialStepLength{ 1.0 };
  double                       m_MinimumStepLength{ 0.01 };
  double                       m_StepReductionFactor{ 0.5 };
  SizeValueType                m_MaximumNumberOfEvaluations{ 5000 };
  SizeValueType                m_MaximumNumberOfIterations{ 1000 };
  double                       m_CurrentStepLength{ 0.0 };
  SizeValueType                m_NumberOfEvaluations{ 0 };
  SizeValueType                m_CurrentIteration{ 0 };
  MeasureType                  m_InitialValue{ 0.0 };
  StopConditionEnum            m_StopCondition{ StopConditionEnum::NotStarted };
  bool                         m_Stop{ false };
  bool                         m_PatternMoves{ false };
  BatchEvaluatorType           m_BatchEvaluator;
  PopulationEvaluator::Pointer m_PopulationEvaluator;
  std::vector<ParametersType>  m_SearchDirections;
};

} // namespace itk

#endif
