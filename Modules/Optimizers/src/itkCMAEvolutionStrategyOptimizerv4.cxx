/*=========================================================================
 *
 *  SpineReg: spine CT registration to X-ray and ultrasound, as ITK classes.
 *
 *=========================================================================*/
#include "itkCMAEvolutionStrategyOptimizerv4.h"
#include "itkCMAEvolutionStrategyCore.h"
#include "itkSerialPopulationEvaluator.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>
#include <stdexcept>

namespace itk
{
CMAEvolutionStrategyOptimizerv4::CMAEvolutionStrategyOptimizerv4()
  : m_TargetValue(-std::numeric_limits<double>::infinity())
  , m_BestValue(std::numeric_limits<double>::infinity())
  , m_CurrentGenerationBestValue(std::numeric_limits<double>::infinity())
{
  this->m_NumberOfIterations = 0;
  m_StopConditionDescription = "Not started";
}

CMAEvolutionStrategyOptimizerv4::~CMAEvolutionStrategyOptimizerv4() = default;

void
CMAEvolutionStrategyOptimizerv4::StopOptimization()
{
  m_Stop = true;
}

const CMAEvolutionStrategyOptimizerv4::StopConditionReturnStringType
CMAEvolutionStrategyOptimizerv4::GetStopConditionDescription() const
{
  return m_StopConditionDescription;
}

void
CMAEvolutionStrategyOptimizerv4::StartOptimization(bool doOnlyInitialization)
{
  if (this->m_Metric.IsNull())
  {
    itkExceptionMacro("No metric set");
  }
  // Checks the scales' size, estimates them if asked.
  Superclass::StartOptimization(doOnlyInitialization);

  const unsigned int n = this->m_Metric->GetNumberOfParameters();
  if (n == 0)
  {
    itkExceptionMacro("The metric has no parameters");
  }
  ScalesType scales = this->GetScales();
  if (scales.GetSize() == 0)
  {
    scales.SetSize(n);
    scales.Fill(1.0);
  }
  if (scales.GetSize() != n)
  {
    itkExceptionMacro("Scales have " << scales.GetSize() << " entries; the metric has " << n << " parameters");
  }
  for (unsigned int i = 0; i < n; ++i)
  {
    if (!(scales[i] > 0.0) || !std::isfinite(scales[i]))
    {
      itkExceptionMacro("Scale " << i << " is " << scales[i] << "; scales must be finite and > 0");
    }
  }
  const bool hasBounds = m_LowerBounds.GetSize() != 0 || m_UpperBounds.GetSize() != 0;
  if (hasBounds && (m_LowerBounds.GetSize() != n || m_UpperBounds.GetSize() != n))
  {
    itkExceptionMacro("Lower and upper bounds need " << n << " entries each (have " << m_LowerBounds.GetSize()
                                                     << " and " << m_UpperBounds.GetSize() << ")");
  }

  PopulationEvaluator::Pointer evaluator = m_PopulationEvaluator;
  if (evaluator.IsNull())
  {
    auto serial = SerialPopulationEvaluator::New();
    serial->SetMetric(this->m_Metric);
    evaluator = serial.GetPointer();
  }
  if (evaluator->GetNumberOfParameters() != 0 && evaluator->GetNumberOfParameters() != n)
  {
    itkExceptionMacro("The population evaluator's metric has " << evaluator->GetNumberOfParameters()
                                                               << " parameters; the optimiser's has " << n);
  }

  const ParametersType x0 = this->m_Metric->GetParameters();
  using Core = spinereg::CMAEvolutionStrategyCore;
  Core::VectorType y0(n);
  for (unsigned int i = 0; i < n; ++i)
  {
    y0[i] = x0[i] * scales[i];
  }
  Core::Settings s;
  s.Sigma0 = m_InitialSigma;
  s.PopulationSize = m_PopulationSize;
  s.Seed = m_Seed;
  s.MaxEvaluations = m_MaximumNumberOfEvaluations;
  s.MaxIterationsPerRun = this->m_NumberOfIterations;
  s.TargetValue = m_TargetValue;
  s.TolFun = m_FunctionTolerance;
  s.TolX = m_ParametersTolerance;
  s.MaxCondition = m_MaximumCondition;
  s.EnableStagnation = m_UseStagnation;
  s.NumberOfRestarts = m_NumberOfRestarts;
  s.IPOPFactor = m_PopulationIncreaseFactor;
  s.BoundHandling = m_ReflectAtBounds ? Core::BoundHandlingType::Reflect : Core::BoundHandlingType::Resample;
  if (hasBounds)
  {
    s.LowerBounds.resize(n);
    s.UpperBounds.resize(n);
    for (unsigned int i = 0; i < n; ++i)
    {
      s.LowerBounds[i] = m_LowerBounds[i] * scales[i];
      s.UpperBounds[i] = m_UpperBounds[i] * scales[i];
    }
  }
  try
  {
    Core::CheckSettings(y0, s);
  }
  catch (const std::invalid_argument & e)
  {
    itkExceptionMacro(<< e.what());
  }

  m_Stop = false;
  m_BestValue = std::numeric_limits<double>::infinity();
  m_BestPosition = x0;
  m_NumberOfEvaluations = 0;
  m_NumberOfRuns = 0;
  m_CurrentRun = 0;
  m_CurrentGenerationInRun = 0;
  this->m_CurrentIteration = 0;
  m_CurrentSigma = m_InitialSigma;
  m_StopConditionDescription = "Running";
  if (doOnlyInitialization)
  {
    return;
  }

  auto toParameters = [&](const Core::VectorType & y) {
    ParametersType p(n);
    for (unsigned int i = 0; i < n; ++i)
    {
      p[i] = y[i] / scales[i];
    }
    return p;
  };
  PopulationEvaluator::PopulationType population;
  auto batch = [&](const std::vector<Core::VectorType> & points, std::vector<double> & values) {
    population.resize(points.size());
    for (size_t k = 0; k < points.size(); ++k)
    {
      population[k] = toParameters(points[k]);
    }
    evaluator->Evaluate(population, values);
  };
  auto callback = [&](const Core::IterationInfo & info) {
    m_CurrentRun = info.Run;
    m_NumberOfRuns = info.Run + 1;
    m_CurrentPopulationSize = info.PopulationSize;
    m_CurrentGenerationInRun = info.Generation;
    this->m_CurrentIteration = info.TotalGenerations;
    m_NumberOfEvaluations = info.Evaluations;
    m_CurrentSigma = info.Sigma;
    m_CurrentGenerationBestValue = info.GenerationBestValue;
    m_BestValue = info.BestValue;
    m_BestPosition = toParameters(*info.BestPoint);
    this->m_CurrentMetricValue = m_BestValue;
    this->m_Metric->SetParameters(m_BestPosition);
    this->InvokeEvent(IterationEvent());
    return !m_Stop;
  };

  this->InvokeEvent(StartEvent());
  Core         core;
  Core::Result result;
  try
  {
    result = core.Minimize(batch, y0, s, callback);
  }
  catch (const std::invalid_argument & e)
  {
    itkExceptionMacro(<< e.what());
  }
  catch (const std::runtime_error & e)
  {
    itkExceptionMacro(<< e.what());
  }
  m_NumberOfEvaluations = result.Evaluations;
  m_NumberOfRuns = result.Runs;
  if (result.BestValue < m_BestValue || m_NumberOfEvaluations == 0)
  {
    m_BestValue = result.BestValue;
    m_BestPosition = toParameters(result.BestPoint);
  }
  this->m_CurrentMetricValue = m_BestValue;
  this->m_Metric->SetParameters(m_BestPosition);
  m_StopConditionDescription = this->GetNameOfClass() + std::string(": ") + result.Description;
  this->InvokeEvent(EndEvent());
}

void
CMAEvolutionStrategyOptimizerv4::PrintSelf(std::ostream & os, Indent indent) const
{
  Superclass::PrintSelf(os, indent);
  os << indent << "InitialSigma: " << m_InitialSigma << std::endl;
  os << indent << "PopulationSize: " << m_PopulationSize << std::endl;
  os << indent << "Seed: " << m_Seed << std::endl;
  os << indent << "NumberOfRestarts: " << m_NumberOfRestarts << std::endl;
  os << indent << "PopulationIncreaseFactor: " << m_PopulationIncreaseFactor << std::endl;
  os << indent << "MaximumNumberOfEvaluations: " << m_MaximumNumberOfEvaluations << std::endl;
  os << indent << "TargetValue: " << m_TargetValue << std::endl;
  os << indent << "FunctionTolerance: " << m_FunctionTolerance << std::endl;
  os << indent << "ParametersTolerance: " << m_ParametersTolerance << std::endl;
  os << indent << "MaximumCondition: " << m_MaximumCondition << std::endl;
  os << indent << "UseStagnation: " << m_UseStagnation << std::endl;
  os << indent << "ReflectAtBounds: " << m_ReflectAtBounds << std::endl;
  os << indent << "LowerBounds: " << m_LowerBounds << std::endl;
  os << indent << "UpperBounds: " << m_UpperBounds << std::endl;
  os << indent << "PopulationEvaluator: " << m_PopulationEvaluator.GetPointer() << std::endl;
  os << indent << "BestValue: " << m_BestValue << std::endl;
  os << indent << "BestPosition: " << m_BestPosition << std::endl;
  os << indent << "NumberOfEvaluations: " << m_NumberOfEvaluations << std::endl;
  os << indent << "NumberOfRuns: " << m_NumberOfRuns << std::endl;
  os << indent << "StopCondition: " << m_StopConditionDescription << std::endl;
}

namespace spinereg
{
CMAESRunsResult
RunIndependentCMAES(ObjectToObjectMetricBase *                                               metric,
                    const CMAEvolutionStrategyOptimizerv4::ParametersType &                  start,
                    double                                                                   startValue,
                    unsigned int                                                             runs,
                    PopulationEvaluator *                                                    evaluator,
                    const std::function<void(CMAEvolutionStrategyOptimizerv4 *, unsigned)> & configure,
                    const std::function<void(SizeValueType, double, bool)> &                 progress)
{
  if (!metric)
  {
    itkGenericExceptionMacro(<< "RunIndependentCMAES: no metric");
  }
  CMAESRunsResult result;
  result.BestPosition = start;
  result.BestValue = startValue;
  for (unsigned run = 0; run < std::max(1u, runs); ++run)
  {
    auto position = start;
    metric->SetParameters(position);
    auto optimizer = CMAEvolutionStrategyOptimizerv4::New();
    if (configure)
    {
      configure(optimizer, run);
    }
    optimizer->SetMetric(metric);
    if (evaluator)
    {
      optimizer->SetPopulationEvaluator(evaluator);
    }
    const SizeValueType                     before = result.Evaluations;
    const double                            bestBefore = result.BestValue;
    const CMAEvolutionStrategyOptimizerv4 * opt = optimizer;
    if (progress)
    {
      optimizer->AddObserver(IterationEvent(), [&progress, opt, before, bestBefore](const EventObject &) {
        progress(before + opt->GetNumberOfEvaluations(), std::min(bestBefore, opt->GetBestValue()), false);
      });
    }
    optimizer->StartOptimization();
    const std::string stop = optimizer->GetStopConditionDescription();
    result.StopConditions.push_back(stop);
    result.Converged = result.Converged && stop.find("MaxEvaluations") == std::string::npos &&
                       stop.find("MaxIterations") == std::string::npos;
    result.Evaluations += optimizer->GetNumberOfEvaluations();
    // CMA-ES does not evaluate its mean: nothing better than the start keeps the start.
    if (optimizer->GetBestValue() < result.BestValue)
    {
      result.BestValue = optimizer->GetBestValue();
      result.BestPosition = optimizer->GetBestPosition();
    }
    if (progress)
    {
      progress(result.Evaluations, result.BestValue, true);
    }
  }
  auto best = result.BestPosition;
  metric->SetParameters(best);
  return result;
}
} // namespace spinereg
} // namespace itk
