/*=========================================================================
 *
 *  SpineReg: spine CT registration to X-ray and ultrasound, as ITK classes.
 *
 *=========================================================================*/
#include "itkSerialPopulationEvaluator.h"
#include "itkThreadPoolPopulationEvaluator.h"

#include "itkMultiThreaderBase.h"
#include "itkPlatformMultiThreader.h"

#include <exception>
#include <sstream>

namespace itk
{
// ---------------------------------------------------------------- Serial

void
SerialPopulationEvaluator::Evaluate(const PopulationType & population, ValuesType & values)
{
  if (m_Metric.IsNull())
  {
    itkExceptionMacro("No metric set");
  }
  this->CheckPopulation(population);
  values.assign(population.size(), 0.0);
  ParametersType p;
  for (size_t k = 0; k < population.size(); ++k)
  {
    p = population[k];
    try
    {
      m_Metric->SetParameters(p);
      values[k] = m_Metric->GetValue();
    }
    catch (const ExceptionObject & e)
    {
      itkExceptionMacro("Evaluating population member " << k << " failed: " << e.GetDescription());
    }
    catch (const std::exception & e)
    {
      itkExceptionMacro("Evaluating population member " << k << " failed: " << e.what());
    }
    this->AddEvaluations(1);
  }
}

unsigned int
SerialPopulationEvaluator::GetNumberOfParameters() const
{
  return m_Metric ? m_Metric->GetNumberOfParameters() : 0u;
}

void
SerialPopulationEvaluator::PrintSelf(std::ostream & os, Indent indent) const
{
  Superclass::PrintSelf(os, indent);
  os << indent << "Metric: " << m_Metric.GetPointer() << std::endl;
}

// ---------------------------------------------------------------- Thread pool

void
ThreadPoolPopulationEvaluator::SetMetricFactory(const MetricFactoryType & factory)
{
  m_MetricFactory = factory;
  m_Clones.clear();
  m_NumberOfParameters = 0;
  this->Modified();
}

void
ThreadPoolPopulationEvaluator::SetNumberOfWorkUnits(unsigned int n)
{
  if (n != m_NumberOfWorkUnits)
  {
    m_NumberOfWorkUnits = n;
    m_Clones.clear();
    m_NumberOfParameters = 0;
    this->Modified();
  }
}

unsigned int
ThreadPoolPopulationEvaluator::GetNumberOfWorkers() const
{
  if (m_NumberOfWorkUnits != 0)
  {
    return m_NumberOfWorkUnits;
  }
  return std::max(1u, static_cast<unsigned int>(MultiThreaderBase::GetGlobalDefaultNumberOfThreads()));
}

void
ThreadPoolPopulationEvaluator::Initialize()
{
  if (!m_MetricFactory)
  {
    itkExceptionMacro("No metric factory set");
  }
  const unsigned int n = this->GetNumberOfWorkers();
  if (n > ITK_MAX_THREADS)
  {
    itkExceptionMacro("NumberOfWorkUnits " << n << " exceeds ITK_MAX_THREADS " << ITK_MAX_THREADS);
  }
  std::vector<MetricType::Pointer> clones;
  for (unsigned int i = 0; i < n; ++i)
  {
    MetricType::Pointer m = m_MetricFactory();
    if (m.IsNull())
    {
      itkExceptionMacro("The metric factory returned no metric for work unit " << i);
    }
    if (i > 0 && m.GetPointer() == clones[0].GetPointer())
    {
      itkExceptionMacro("The metric factory must return a new metric at each call");
    }
    if (i > 0 && m->GetNumberOfParameters() != clones[0]->GetNumberOfParameters())
    {
      itkExceptionMacro("The metric factory's clones differ in their number of parameters");
    }
    clones.push_back(m);
  }
  m_Clones = clones;
  m_NumberOfParameters = m_Clones[0]->GetNumberOfParameters();
}

ThreadPoolPopulationEvaluator::MetricType *
ThreadPoolPopulationEvaluator::GetMetricClone(unsigned int i) const
{
  if (i >= m_Clones.size())
  {
    itkExceptionMacro("No clone " << i << " (" << m_Clones.size() << " made; call Initialize() first)");
  }
  return m_Clones[i].GetPointer();
}

namespace
{
struct ThreadPoolBatch
{
  const PopulationEvaluator::PopulationType *      Population;
  PopulationEvaluator::ValuesType *                Values;
  std::vector<ObjectToObjectMetricBase::Pointer> * Clones;
  unsigned int                                     NumberOfUnits;
  std::vector<std::string>                         Errors;   // per member; empty = fine
  std::vector<char>                                HasError; // per member
  std::vector<char>                                UnitDone; // per work unit
};

/** Evaluates the members of one work unit (k = unit, unit + N, ...) on its clone. */
void
RunUnit(ThreadPoolBatch * batch, unsigned int unit)
{
  ObjectToObjectMetricBase *               metric = (*batch->Clones)[unit].GetPointer();
  ObjectToObjectMetricBase::ParametersType p;
  for (size_t k = unit; k < batch->Population->size(); k += batch->NumberOfUnits)
  {
    try
    {
      p = (*batch->Population)[k];
      metric->SetParameters(p);
      (*batch->Values)[k] = metric->GetValue();
    }
    catch (const ExceptionObject & e)
    {
      batch->HasError[k] = 1;
      batch->Errors[k] = e.GetDescription();
    }
    catch (const std::exception & e)
    {
      batch->HasError[k] = 1;
      batch->Errors[k] = e.what();
    }
    catch (...)
    {
      batch->HasError[k] = 1;
      batch->Errors[k] = "unknown exception";
    }
  }
  batch->UnitDone[unit] = 1;
}

ITK_THREAD_RETURN_FUNCTION_CALL_CONVENTION
ThreadPoolCallback(void * arg)
{
  auto *             info = static_cast<MultiThreaderBase::WorkUnitInfo *>(arg);
  auto *             batch = static_cast<ThreadPoolBatch *>(info->UserData);
  const unsigned int unit = info->WorkUnitID;
  if (unit < batch->NumberOfUnits)
  {
    RunUnit(batch, unit);
  }
  return ITK_THREAD_RETURN_DEFAULT_VALUE;
}
} // namespace

void
ThreadPoolPopulationEvaluator::Evaluate(const PopulationType & population, ValuesType & values)
{
  if (m_Clones.empty())
  {
    this->Initialize();
  }
  this->CheckPopulation(population);
  values.assign(population.size(), 0.0);
  if (population.empty())
  {
    return;
  }
  ThreadPoolBatch batch;
  batch.Population = &population;
  batch.Values = &values;
  batch.Clones = &m_Clones;
  batch.NumberOfUnits = static_cast<unsigned int>(m_Clones.size());
  batch.Errors.assign(population.size(), std::string());
  batch.HasError.assign(population.size(), 0);
  const unsigned int used = static_cast<unsigned int>(std::min<size_t>(m_Clones.size(), population.size()));
  batch.UnitDone.assign(batch.NumberOfUnits, 0);
  if (used > 1)
  {
    auto threader = PlatformMultiThreader::New();
    threader->SetNumberOfWorkUnits(used);
    threader->SetSingleMethod(ThreadPoolCallback, &batch);
    threader->SingleMethodExecute();
  }
  // Any unit the threader did not run (one member, or a threader limited by
  // ITK_GLOBAL_MAXIMUM_NUMBER_OF_THREADS) runs here, on its own clone: the
  // values do not change.
  for (unsigned int u = 0; u < used; ++u)
  {
    if (!batch.UnitDone[u])
    {
      RunUnit(&batch, u);
    }
  }
  this->AddEvaluations(population.size());
  for (size_t k = 0; k < population.size(); ++k)
  {
    if (batch.HasError[k])
    {
      itkExceptionMacro("Evaluating population member " << k << " on work unit " << (k % batch.NumberOfUnits)
                                                        << " failed: " << batch.Errors[k]);
    }
  }
}

void
ThreadPoolPopulationEvaluator::PrintSelf(std::ostream & os, Indent indent) const
{
  Superclass::PrintSelf(os, indent);
  os << indent << "NumberOfWorkUnits: " << m_NumberOfWorkUnits << std::endl;
  os << indent << "Clones: " << m_Clones.size() << std::endl;
  os << indent << "HasMetricFactory: " << (m_MetricFactory ? "yes" : "no") << std::endl;
}
} // namespace itk
