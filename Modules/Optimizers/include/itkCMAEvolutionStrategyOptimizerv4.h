/*=========================================================================
 *
 *  SpineReg: spine CT registration to X-ray and ultrasound, as ITK classes.
 *
 *=========================================================================*/
#ifndef itkCMAEvolutionStrategyOptimizerv4_h
#define itkCMAEvolutionStrategyOptimizerv4_h

#include "SpineRegOptimizersExport.h"
#include "itkObjectToObjectOptimizerBase.h"
#include "itkPopulationEvaluator.h"

#include <functional>
#include <string>
#include <vector>

namespace itk
{
/** \class CMAEvolutionStrategyOptimizerv4
 * \brief (mu/mu_w, lambda)-CMA-ES with IPOP restarts for ITK's v4 framework.
 *
 * A thin adapter over spinereg::CMAEvolutionStrategyCore (see its comment
 * for the formulation, the stopping tests and the bound handling). The metric
 * value is MINIMISED.
 *
 * Scales: the search runs in scaled coordinates y_i = s_i x_i (ITK's
 * convention: a parameter with a large scale moves less), so one
 * InitialSigma fits parameters in mm and in radians; e.g. an Euler3D
 * transform with scales (1,1,1, 1/10,1/10,1/10) and InitialSigma 0.1
 * samples rotations with sd 0.1 rad and translations with sd 1 mm.
 * Bounds are given in parameter units (unscaled) and are never left.
 *
 * Members of each generation are evaluated by the PopulationEvaluator
 * (default: a SerialPopulationEvaluator on the metric); for threads or MPI
 * ranks set a ThreadPool or MPI evaluator. The metric set on the optimiser
 * gives the initial position and, at the end (and before every
 * IterationEvent), receives the best position seen, so GetCurrentPosition()
 * and GetValue() report the best point seen so far; GetCurrentMetricValue()
 * is its value. StartEvent, IterationEvent (once per generation) and EndEvent
 * are invoked. Results are the same for any number of threads or ranks.
 *
 * \ingroup SpineRegOptimizers
 */
class SpineRegOptimizers_EXPORT CMAEvolutionStrategyOptimizerv4 : public ObjectToObjectOptimizerBaseTemplate<double>
{
public:
  ITK_DISALLOW_COPY_AND_MOVE(CMAEvolutionStrategyOptimizerv4);

  using Self = CMAEvolutionStrategyOptimizerv4;
  using Superclass = ObjectToObjectOptimizerBaseTemplate<double>;
  using Pointer = SmartPointer<Self>;
  using ConstPointer = SmartPointer<const Self>;

  itkNewMacro(Self);
  itkTypeMacro(CMAEvolutionStrategyOptimizerv4, ObjectToObjectOptimizerBaseTemplate);

  using ParametersType = Superclass::ParametersType;
  using MeasureType = Superclass::MeasureType;
  using ScalesType = Superclass::ScalesType;

  /** Initial step size in scaled coordinates (> 0). Default 0.3. */
  itkSetMacro(InitialSigma, double);
  itkGetConstMacro(InitialSigma, double);

  /** Population of the first run; 0 = 4 + floor(3 ln n). Default 0. */
  itkSetMacro(PopulationSize, unsigned int);
  itkGetConstMacro(PopulationSize, unsigned int);

  /** Seed of the random generator. Default 0. */
  itkSetMacro(Seed, uint64_t);
  itkGetConstMacro(Seed, uint64_t);

  /** IPOP restarts after the first run. Default 0. */
  itkSetMacro(NumberOfRestarts, unsigned int);
  itkGetConstMacro(NumberOfRestarts, unsigned int);

  /** Population multiplier per restart (>= 1). Default 2. */
  itkSetMacro(PopulationIncreaseFactor, double);
  itkGetConstMacro(PopulationIncreaseFactor, double);

  /** Budget of metric evaluations over all runs; 0 = unlimited. Default 10000. */
  itkSetMacro(MaximumNumberOfEvaluations, SizeValueType);
  itkGetConstMacro(MaximumNumberOfEvaluations, SizeValueType);

  /** NumberOfIterations (from the base class) is the maximum number of
   * generations per run; 0 = unlimited (the default here). */

  /** Stop when a value <= TargetValue is seen. Default -infinity. */
  itkSetMacro(TargetValue, double);
  itkGetConstMacro(TargetValue, double);

  /** TolFun on value ranges. Default 1e-12. */
  itkSetMacro(FunctionTolerance, double);
  itkGetConstMacro(FunctionTolerance, double);

  /** TolX in scaled coordinates; < 0 = 1e-12 InitialSigma. Default -1. */
  itkSetMacro(ParametersTolerance, double);
  itkGetConstMacro(ParametersTolerance, double);

  /** Maximum condition number of the covariance. Default 1e14. */
  itkSetMacro(MaximumCondition, double);
  itkGetConstMacro(MaximumCondition, double);

  /** Stagnation test. Default on. */
  itkSetMacro(UseStagnation, bool);
  itkGetConstMacro(UseStagnation, bool);
  itkBooleanMacro(UseStagnation);

  /** Box bounds in parameter units; both empty = none. \param b one entry per parameter. */
  void
  SetLowerBounds(const ParametersType & b)
  {
    m_LowerBounds = b;
    this->Modified();
  }
  itkGetConstReferenceMacro(LowerBounds, ParametersType);
  void
  SetUpperBounds(const ParametersType & b)
  {
    m_UpperBounds = b;
    this->Modified();
  }
  itkGetConstReferenceMacro(UpperBounds, ParametersType);

  /** Bound handling: false (default) = resampling (truncated sampling),
   * true = periodic reflection, better when the optimum lies on a bound.
   * See spinereg::CMAEvolutionStrategyCore. */
  itkSetMacro(ReflectAtBounds, bool);
  itkGetConstMacro(ReflectAtBounds, bool);
  itkBooleanMacro(ReflectAtBounds);

  /** Evaluates each generation; null = serial on the metric. */
  itkSetObjectMacro(PopulationEvaluator, PopulationEvaluator);
  itkGetModifiableObjectMacro(PopulationEvaluator, PopulationEvaluator);

  /** Runs the optimisation. \param doOnlyInitialization only check and set up. */
  void
  StartOptimization(bool doOnlyInitialization = false) override;

  /** Asks the run to stop after the current generation. */
  void
  StopOptimization();

  const StopConditionReturnStringType
  GetStopConditionDescription() const override;

  /** Best value seen (= GetCurrentMetricValue() after the run). */
  itkGetConstMacro(BestValue, double);
  /** Best parameters seen. */
  itkGetConstReferenceMacro(BestPosition, ParametersType);
  /** Current step size (scaled coordinates). */
  itkGetConstMacro(CurrentSigma, double);
  /** Metric evaluations so far (all runs). */
  itkGetConstMacro(NumberOfEvaluations, SizeValueType);
  /** Runs so far (1 + restarts done) and the current run's index. */
  itkGetConstMacro(NumberOfRuns, unsigned int);
  itkGetConstMacro(CurrentRun, unsigned int);
  /** Population size of the current run. */
  itkGetConstMacro(CurrentPopulationSize, unsigned int);
  /** Generation within the current run. */
  itkGetConstMacro(CurrentGenerationInRun, SizeValueType);
  /** Best value in the last generation. */
  itkGetConstMacro(CurrentGenerationBestValue, double);

protected:
  CMAEvolutionStrategyOptimizerv4();
  ~CMAEvolutionStrategyOptimizerv4() override;
  void
  PrintSelf(std::ostream & os, Indent indent) const override;

private:
  double         m_InitialSigma{ 0.3 };
  unsigned int   m_PopulationSize{ 0 };
  uint64_t       m_Seed{ 0 };
  unsigned int   m_NumberOfRestarts{ 0 };
  double         m_PopulationIncreaseFactor{ 2.0 };
  SizeValueType  m_MaximumNumberOfEvaluations{ 10000 };
  double         m_TargetValue;
  double         m_FunctionTolerance{ 1e-12 };
  double         m_ParametersTolerance{ -1.0 };
  double         m_MaximumCondition{ 1e14 };
  bool           m_UseStagnation{ true };
  bool           m_ReflectAtBounds{ false };
  ParametersType m_LowerBounds;
  ParametersType m_UpperBounds;

  PopulationEvaluator::Pointer m_PopulationEvaluator;

  bool           m_Stop{ false };
  double         m_BestValue;
  ParametersType m_BestPosition;
  double         m_CurrentSigma{ 0.0 };
  SizeValueType  m_NumberOfEvaluations{ 0 };
  unsigned int   m_NumberOfRuns{ 0 };
  unsigned int   m_CurrentRun{ 0 };
  unsigned int   m_CurrentPopulationSize{ 0 };
  SizeValueType  m_CurrentGenerationInRun{ 0 };
  double         m_CurrentGenerationBestValue;
  std::string    m_StopConditionDescription;
};

namespace spinereg
{
/** What RunIndependentCMAES returns. */
struct CMAESRunsResult
{
  /** The best position of all runs; the start when no run found a lower value. */
  CMAEvolutionStrategyOptimizerv4::ParametersType BestPosition;
  double                                          BestValue{ 0.0 };
  /** Metric evaluations of all runs (the start's value is not counted). */
  SizeValueType Evaluations{ 0 };
  /** No run stopped on its evaluation or generation budget. */
  bool Converged{ true };
  /** Each run's GetStopConditionDescription(). */
  std::vector<std::string> StopConditions;
};

/** The best of `runs` independent CMA-ES runs from one start. Before each run
 * the metric is put at `start` and configure(optimizer, run) sets up a new
 * optimiser (seed, sigma, scales, bounds, budget, ...); the metric and the
 * population evaluator (may be null: serial) are then set on it. After every
 * generation and at the end of every run, progress(evaluations, best, runEnd)
 * receives the evaluations of all runs so far and the best value so far, the
 * start's value included. The lowest value wins (the start's when no run beats
 * it); the metric is left at the winner's position.
 * \param metric the measure to minimise
 * \param start the start of every run
 * \param startValue the metric's value at the start
 * \param runs the number of runs (0 counts as 1)
 * \param evaluator evaluates each generation, or null
 * \param configure sets up run `run`'s optimiser
 * \param progress may be empty
 * \ingroup SpineRegOptimizers */
SpineRegOptimizers_EXPORT CMAESRunsResult
RunIndependentCMAES(ObjectToObjectMetricBase *                                               metric,
                    const CMAEvolutionStrategyOptimizerv4::ParametersType &                  start,
                    double                                                                   startValue,
                    unsigned int                                                             runs,
                    PopulationEvaluator *                                                    evaluator,
                    const std::function<void(CMAEvolutionStrategyOptimizerv4 *, unsigned)> & configure,
                    const std::function<void(SizeValueType, double, bool)> &                 progress);
} // namespace spinereg
} // namespace itk

#endif
