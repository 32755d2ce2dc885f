/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkBCLC2Metric.h"

#include <cmath>

namespace itk
{
void
BCLC2Metric::CheckReady() const
{
  if (!m_SimilarityMetric || !m_ConstraintTerm)
  {
    itkExceptionMacro(<< "BCLC2: the similarity metric and the constraint term are both required");
  }
  if (m_SimilarityMetric->GetParameterization() != m_ConstraintTerm->GetParameterization() ||
      !m_SimilarityMetric->GetParameterization())
  {
    itkExceptionMacro(<< "BCLC2: LC2 and the constraint term must share one per-vertebra parameterisation");
  }
}

void
BCLC2Metric::Initialize()
{
  CheckReady();
  if (!(m_Sigma >= 0.0) || !std::isfinite(m_Sigma))
  {
    itkExceptionMacro(<< "BCLC2: sigma must be finite and >= 0; got " << m_Sigma);
  }
  m_ConstraintTerm->Initialize();
  m_SimilarityMetric->Initialize();
}

BCLC2Metric::MeasureType
BCLC2Metric::GetValue() const
{
  CheckReady();
  const double v = m_SimilarityMetric->GetValue();
  m_LastLC2 = m_SimilarityMetric->GetLastEvaluationHadNoOverlap() ? 0.0 : -v;
  m_LastEnergy = m_ConstraintTerm->GetValue();
  return v + m_Sigma * m_LastEnergy;
}

void
BCLC2Metric::GetDerivative(DerivativeType & derivative) const
{
  MeasureType v;
  GetValueAndDerivative(v, derivative);
}

void
BCLC2Metric::GetValueAndDerivative(MeasureType & value, DerivativeType & derivative) const
{
  CheckReady();
  MeasureType    v1, v2;
  DerivativeType d2;
  m_SimilarityMetric->GetValueAndDerivative(v1, derivative);
  m_ConstraintTerm->GetValueAndDerivative(v2, d2);
  for (unsigned i = 0; i < derivative.GetSize(); ++i)
  {
    derivative[i] += m_Sigma * d2[i];
  }
  m_LastLC2 = -v1;
  m_LastEnergy = v2;
  value = v1 + m_Sigma * v2;
}

BCLC2Metric::NumberOfParametersType
BCLC2Metric::GetNumberOfParameters() const
{
  return m_SimilarityMetric ? m_SimilarityMetric->GetNumberOfParameters() : 0;
}

void
BCLC2Metric::SetParameters(ParametersType & params)
{
  CheckReady();
  m_SimilarityMetric->SetParameters(params);
}

const BCLC2Metric::ParametersType &
BCLC2Metric::GetParameters() const
{
  CheckReady();
  return m_SimilarityMetric->GetParameters();
}

void
BCLC2Metric::UpdateTransformParameters(const DerivativeType & derivative, ParametersValueType factor)
{
  CheckReady();
  m_SimilarityMetric->UpdateTransformParameters(derivative, factor);
}

LightObject::Pointer
BCLC2Metric::InternalClone() const
{
  CheckReady();
  Pointer c = Self::New();
  c->m_Sigma = m_Sigma;
  GroupwiseLC2Metric::Pointer          s = m_SimilarityMetric->Clone();
  BiomechanicalConstraintTerm::Pointer t = m_ConstraintTerm->Clone();
  t->SetParameterization(s->GetParameterization());
  c->m_SimilarityMetric = s;
  c->m_ConstraintTerm = t;
  return c.GetPointer();
}

void
BCLC2Metric::PrintSelf(std::ostream & os, Indent indent) const
{
  Superclass::PrintSelf(os, indent);
  os << indent << "Sigma: " << m_Sigma << std::endl;
  os << indent << "SimilarityMetric: " << m_SimilarityMetric.GetPointer() << std::endl;
  os << indent << "ConstraintTerm: " << m_ConstraintTerm.GetPointer() << std::endl;
}
} // namespace itk
