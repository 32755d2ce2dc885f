/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkVolumeGradientPopulationEvaluator.h"
#include "itkMultiThreaderBase.h"

#include <algorithm>
#include <exception>
#include <mutex>
#include <string>

namespace itk
{
VolumeGradientPopulationEvaluator::VolumeGradientPopulationEvaluator()
  : m_NumberOfWorkUnits(std::max(1u, MultiThreaderBase::GetGlobalDefaultNumberOfThreads()))
{}

void
VolumeGradientPopulationEvaluator::Evaluate(const PopulationType & population, ValuesType & values)
{
  if (m_Metric.IsNull())
  {
    itkExceptionMacro("No metric set");
  }
  this->CheckPopulation(population);
  values.assign(population.size(), 0.0);
  if (population.empty())
  {
    return;
  }
  // The first failure, by member index, reported once every thread has stopped.
  std::mutex  lock;
  bool        failed = false;
  size_t      failedMember = 0;
  std::string why;
  auto        mt = MultiThreaderBase::New();
  mt->SetNumberOfWorkUnits(std::min<unsigned>(m_NumberOfWorkUnits, population.size()));
  mt->ParallelizeArray(
    0,
    population.size(),
    [&](SizeValueType k) {
      try
      {
        values[k] = m_Metric->EvaluateAt(population[k], 1);
      }
      catch (const std::exception & e)
      {
        const auto *                text = dynamic_cast<const ExceptionObject *>(&e);
        std::lock_guard<std::mutex> g(lock);
        if (!failed || k < failedMember)
        {
          failed = true;
          failedMember = k;
          why = text ? text->GetDescription() : e.what();
        }
      }
    },
    nullptr);
  if (failed)
  {
    itkExceptionMacro("Evaluating population member " << failedMember << " failed: " << why);
  }
  this->AddEvaluations(population.size());
}

unsigned int
VolumeGradientPopulationEvaluator::GetNumberOfParameters() const
{
  return m_Metric ? m_Metric->GetNumberOfParameters() : 0;
}

void
VolumeGradientPopulationEvaluator::PrintSelf(std::ostream & os, Indent indent) const
{
  Superclass::PrintSelf(os, indent);
  os << indent << "Metric: " << m_Metric.GetPointer() << std::endl;
  os << indent << "NumberOfWorkUnits: " << m_NumberOfWorkUnits << std::endl;
}
} // namespace itk
