/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkBestNeighborOptimizerv4.h"
#include "itkMultiThreaderBase.h"

#include <cmath>
#include <sstream>

namespace itk
{
BestNeighborOptimizerv4::BestNeighborOptimizerv4()
{
  this->m_NumberOfWorkUnits = MultiThreaderBase::GetGlobalDefaultNumberOfThreads();
}

void
BestNeighborOptimizerv4::EvaluateBatch(const PopulationType & population, ValuesType & values)
{
  values.assign(population.size(), 0.0);
  if (m_PopulationEvaluator)
  {
    m_PopulationEvaluator->Evaluate(population, values);
    if (values.size() != population.size())
    {
      itkExceptionMacro(<< "the population evaluator returned " << values.size() << " values for " << population.size()
                        << " members");
    }
  }
  else if (m_BatchEvaluator)
  {
    m_BatchEvaluator(population, values);
    if (values.size() != population.size())
    {
      itkExceptionMacro(<< "the batch evaluator returned " << values.size() << " values for " << population.size()
                        << " members");
    }
  }
  else
  {
    for (size_t k = 0; k < population.size(); ++k)
    {
      ParametersType p = population[k];
      this->m_Metric->SetParameters(p);
      values[k] = this->m_Metric->GetValue();
    }
  }
  m_NumberOfEvaluations += population.size();
}

void
BestNeighborOptimizerv4::StartOptimization(bool doOnlyInitialization)
{
  if (!this->m_Metric)
  {
    itkExceptionMacro(<< "no metric set");
  }
  if (!(m_InitialStepLength > 0.0) || !(m_MinimumStepLength > 0.0) ||
      !(m_StepReductionFactor > 0.0 && m_StepReductionFactor < 1.0))
  {
    itkExceptionMacro(<< "need InitialStepLength > 0, MinimumStepLength > 0 and 0 < StepReductionFactor < 1");
  }
  Superclass::StartOptimization(doOnlyInitialization);
  const unsigned n = this->m_Metric->GetNumberOfParameters();
  const auto &   scales = this->GetScales();
  if (scales.GetSize() != n)
  {
    itkExceptionMacro(<< "Scales has " << scales.GetSize() << " entries, the metric " << n << " parameters");
  }
  for (unsigned k = 0; k < n; ++k)
  {
    if (!(scales[k] > 0.0) || !std::isfinite(scales[k]))
    {
      itkExceptionMacro(<< "Scales must be positive and finite (entry " << k << " is " << scales[k] << ")");
    }
  }
  // The moves along given directions, as parameter offsets per unit step
  // (none: along the parameter axes, by step / Scales[k]).
  std::vector<ParametersType> moves;
  for (size_t j = 0; j < m_SearchDirections.size(); ++j)
  {
    const ParametersType & D = m_SearchDirections[j];
    double                 norm = 0.0;
    bool                   finite = D.GetSize() == n;
    for (unsigned k = 0; finite && k < n; ++k)
    {
      finite = std::isfinite(D[k]);
      norm += D[k] * D[k];
    }
    if (D.GetSize() != n || !finite || !(norm > 0.0))
    {
      itkExceptionMacro(<< "search direction " << j << " must have " << n << " finite entries, not all zero (it has "
                        << D.GetSize() << ")");
    }
    ParametersType d(n);
    for (unsigned k = 0; k < n; ++k)
    {
      d[k] = D[k] / std::sqrt(norm) / scales[k];
    }
    moves.push_back(d);
  }
  const bool   axes = moves.empty();
  const size_t m = axes ? n : moves.size();
  m_NumberOfEvaluations = 0;
  m_CurrentIteration = 0;
  m_CurrentStepLength = m_InitialStepLength;
  m_Stop = false;
  m_StopCondition = StopConditionEnum::NotStarted;
  if (doOnlyInitialization)
  {
    return;
  }
  ParametersType x = this->m_Metric->GetParameters();
  {
    PopulationType one(1, x);
    ValuesType     v;
    this->EvaluateBatch(one, v);
    this->m_CurrentMetricValue = v[0];
  }
  m_InitialValue = this->m_CurrentMetricValue;
  this->InvokeEvent(StartEvent());
  PopulationType neighbours(2 * m, x);
  ValuesType     values;
  // Pattern moves: the positions before the last two successful moves.
  std::vector<ParametersType> moved;
  while (true)
  {
    if (m_Stop)
    {
      m_StopCondition = StopConditionEnum::StopRequested;
      break;
    }
    if (m_CurrentStepLength < m_MinimumStepLength)
    {
      m_StopCondition = StopConditionEnum::MinimumStepReached;
      break;
    }
    if (m_NumberOfEvaluations + 2 * m > m_MaximumNumberOfEvaluations)
    {
      m_StopCondition = StopConditionEnum::MaximumEvaluationsReached;
      break;
    }
    if (m_CurrentIteration >= m_MaximumNumberOfIterations)
    {
      m_StopCondition = StopConditionEnum::MaximumIterationsReached;
      break;
    }
    for (size_t j = 0; j < m; ++j)
    {
      neighbours[2 * j] = x;
      neighbours[2 * j + 1] = x;
      if (axes)
      {
        neighbours[2 * j][j] += m_CurrentStepLength / scales[j];
        neighbours[2 * j + 1][j] -= m_CurrentStepLength / scales[j];
        continue;
      }
      for (unsigned k = 0; k < n; ++k)
      {
        neighbours[2 * j][k] += m_CurrentStepLength * moves[j][k];
        neighbours[2 * j + 1][k] -= m_CurrentStepLength * moves[j][k];
      }
    }
    this->EvaluateBatch(neighbours, values);
    ++m_CurrentIteration;
    size_t best = 0;
    for (size_t k = 1; k < values.size(); ++k)
    {
      if (values[k] < values[best])
      {
        best = k;
      }
    }
    if (values[best] < this->m_CurrentMetricValue)
    {
      if (m_PatternMoves)
      {
        moved.push_back(x); // the positions before the last successful moves (at most two kept)
      }
      x = neighbours[best];
      this->m_CurrentMetricValue = values[best];
      if (m_PatternMoves && moved.size() >= 2)
      {
        ParametersType direction = x;
        for (unsigned k = 0; k < n; ++k)
        {
          direction[k] -= moved[moved.size() - 2][k];
        }
        // The doubling stops at 64 initial steps (scaled): where the measure
        // keeps improving along a direction it barely sees (one view's depth)
        // it would otherwise run off to an infinite pose.
        auto scaledLength = [&](const ParametersType & d) {
          double sum = 0.0;
          for (unsigned k = 0; k < n; ++k)
          {
            sum += d[k] * scales[k] * d[k] * scales[k];
          }
          return std::sqrt(sum);
        };
        while (!m_Stop && m_NumberOfEvaluations + 1 + 2 * m <= m_MaximumNumberOfEvaluations &&
               scaledLength(direction) <= 64.0 * m_InitialStepLength)
        {
          PopulationType one(1, x);
          for (unsigned k = 0; k < n; ++k)
          {
            one[0][k] += direction[k];
          }
          ValuesType v;
          this->EvaluateBatch(one, v);
          if (!(v[0] < this->m_CurrentMetricValue))
          {
            break;
          }
          x = one[0];
          this->m_CurrentMetricValue = v[0];
          for (unsigned k = 0; k < n; ++k)
          {
            direction[k] *= 2.0;
          }
        }
        moved.erase(moved.begin());
      }
    }
    else
    {
      m_CurrentStepLength *= m_StepReductionFactor;
      moved.clear();
    }
    this->m_Metric->SetParameters(x);
    this->InvokeEvent(IterationEvent());
  }
  this->m_Metric->SetParameters(x);
  this->InvokeEvent(EndEvent());
}

const BestNeighborOptimizerv4::StopConditionReturnStringType
BestNeighborOptimizerv4::GetStopConditionDescription() const
{
  std::ostringstream os;
  switch (m_StopCondition)
  {
    case StopConditionEnum::NotStarted:
      os << "not started";
      break;
    case StopConditionEnum::MinimumStepReached:
      os << "step " << m_CurrentStepLength << " below the minimum " << m_MinimumStepLength;
      break;
    case StopConditionEnum::MaximumEvaluationsReached:
      os << "evaluation budget of " << m_MaximumNumberOfEvaluations << " reached";
      break;
    case StopConditionEnum::MaximumIterationsReached:
      os << "maximum of " << m_MaximumNumberOfIterations << " iterations reached";
      break;
    case StopConditionEnum::StopRequested:
      os << "stop requested";
      break;
  }
  return os.str();
}

void
BestNeighborOptimizerv4::PrintSelf(std::ostream & os, Indent indent) const
{
  Superclass::PrintSelf(os, indent);
  os << indent << "InitialStepLength: " << m_InitialStepLength << std::endl;
  os << indent << "MinimumStepLength: " << m_MinimumStepLength << std::endl;
  os << indent << "StepReductionFactor: " << m_StepReductionFactor << std::endl;
  os << indent << "MaximumNumberOfEvaluations: " << m_MaximumNumberOfEvaluations << std::endl;
  os << indent << "MaximumNumberOfIterations: " << m_MaximumNumberOfIterations << std::endl;
  os << indent << "PatternMoves: " << m_PatternMoves << std::endl;
  os << indent << "SearchDirections: " << m_SearchDirections.size()
     << (m_SearchDirections.empty() ? " (the parameter axes)" : "") << std::endl;
  os << indent << "CurrentStepLength: " << m_CurrentStepLength << std::endl;
  os << indent << "NumberOfEvaluations: " << m_NumberOfEvaluations << std::endl;
  os << indent << "StopCondition: " << GetStopConditionDescription() << std::endl;
}

} // namespace itk
