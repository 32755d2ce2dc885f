/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkParameterSubsetMetric.h"

#include <algorithm>

namespace itk
{
void
ParameterSubsetMetric::SetFullParameters(const ParametersType & full)
{
  m_Full = full;
  m_Ready = false;
  this->Modified();
}

void
ParameterSubsetMetric::SetActiveParameters(const std::vector<unsigned int> & indices)
{
  m_Active = indices;
  m_Ready = false;
  this->Modified();
}

void
ParameterSubsetMetric::Initialize()
{
  m_Ready = false;
  if (!m_Metric)
  {
    itkExceptionMacro(<< "parameter subset metric: no metric set");
  }
  const auto n = m_Metric->GetNumberOfParameters();
  if (m_Full.GetSize() != n)
  {
    itkExceptionMacro(<< "parameter subset metric: the full vector has " << m_Full.GetSize()
                      << " parameters, the metric " << n);
  }
  if (m_Active.empty())
  {
    itkExceptionMacro(<< "parameter subset metric: no active parameter");
  }
  std::vector<unsigned int> sorted = m_Active;
  std::sort(sorted.begin(), sorted.end());
  if (sorted.back() >= n || std::adjacent_find(sorted.begin(), sorted.end()) != sorted.end())
  {
    itkExceptionMacro(<< "parameter subset metric: the active indices must be distinct and below " << n);
  }
  m_Subset.SetSize(static_cast<unsigned>(m_Active.size()));
  for (size_t k = 0; k < m_Active.size(); ++k)
  {
    m_Subset[static_cast<unsigned>(k)] = m_Full[m_Active[k]];
  }
  m_Ready = true;
  PushToMetric();
}

void
ParameterSubsetMetric::CheckReady() const
{
  if (!m_Ready)
  {
    itkExceptionMacro(<< "parameter subset metric: Initialize() has not been called (or failed)");
  }
}

void
ParameterSubsetMetric::PushToMetric()
{
  ParametersType full = m_Full;
  for (size_t k = 0; k < m_Active.size(); ++k)
  {
    full[m_Active[k]] = m_Subset[static_cast<unsigned>(k)];
  }
  m_Metric->SetParameters(full);
}

void
ParameterSubsetMetric::SetParameters(ParametersType & params)
{
  CheckReady();
  if (params.GetSize() != m_Subset.GetSize())
  {
    itkExceptionMacro(<< "parameter subset metric: " << params.GetSize() << " parameters given, " << m_Subset.GetSize()
                      << " expected");
  }
  m_Subset = params;
  PushToMetric();
}

void
ParameterSubsetMetric::UpdateTransformParameters(const DerivativeType & derivative, ParametersValueType factor)
{
  CheckReady();
  if (derivative.GetSize() != m_Subset.GetSize())
  {
    itkExceptionMacro(<< "parameter subset metric: a derivative of " << derivative.GetSize() << " for "
                      << m_Subset.GetSize() << " parameters");
  }
  for (unsigned k = 0; k < m_Subset.GetSize(); ++k)
  {
    m_Subset[k] += factor * derivative[k];
  }
  PushToMetric();
}

ParameterSubsetMetric::MeasureType
ParameterSubsetMetric::GetValue() const
{
  CheckReady();
  return m_Metric->GetValue();
}

void
ParameterSubsetMetric::GetDerivative(DerivativeType & derivative) const
{
  MeasureType value;
  GetValueAndDerivative(value, derivative);
}

void
ParameterSubsetMetric::GetValueAndDerivative(MeasureType & value, DerivativeType & derivative) const
{
  CheckReady();
  DerivativeType full;
  m_Metric->GetValueAndDerivative(value, full);
  derivative.SetSize(m_Subset.GetSize());
  for (size_t k = 0; k < m_Active.size(); ++k)
  {
    derivative[static_cast<unsigned>(k)] = full[m_Active[k]];
  }
}

LightObject::Pointer
ParameterSubsetMetric::InternalClone() const
{
  Pointer c = Self::New();
  if (m_Metric)
  {
    LightObject::Pointer inner = m_Metric->Clone();
    c->m_Metric = dynamic_cast<ObjectToObjectMetricBase *>(inner.GetPointer());
  }
  c->m_Full = m_Full;
  c->m_Subset = m_Subset;
  c->m_Active = m_Active;
  c->m_Ready = m_Ready && c->m_Metric;
  if (c->m_Ready)
  {
    c->PushToMetric();
  }
  return c.GetPointer();
}

void
ParameterSubsetMetric::PrintSelf(std::ostream & os, Indent indent) const
{
  Superclass::PrintSelf(os, indent);
  os << indent << "Metric: " << m_Metric.GetPointer() << std::endl;
  os << indent << "ActiveParameters: " << m_Active.size() << " of " << m_Full.GetSize() << std::endl;
}
} // namespace itk
