/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkVertebraBlockMetricBase.h"

namespace itk
{
VertebraRigidParameterization *
VertebraBlockMetricBase::GetParameterizationOrThrow() const
{
  if (!m_Parameterization)
  {
    itkExceptionMacro(<< this->GetNameOfClass() << ": no parameterisation (SetParameterization)");
  }
  return m_Parameterization.GetPointer();
}

VertebraBlockMetricBase::NumberOfParametersType
VertebraBlockMetricBase::GetNumberOfParameters() const
{
  return m_Parameterization ? m_Parameterization->GetNumberOfParameters() : 0;
}

void
VertebraBlockMetricBase::SetParameters(ParametersType & params)
{
  GetParameterizationOrThrow()->SetParameters(params);
}

const VertebraBlockMetricBase::ParametersType &
VertebraBlockMetricBase::GetParameters() const
{
  return GetParameterizationOrThrow()->GetParameters();
}

void
VertebraBlockMetricBase::UpdateTransformParameters(const DerivativeType & derivative, ParametersValueType factor)
{
  GetParameterizationOrThrow()->UpdateParameters(derivative, factor);
}

void
VertebraBlockMetricBase::PrintSelf(std::ostream & os, Indent indent) const
{
  Superclass::PrintSelf(os, indent);
  os << indent << "Parameterization: " << m_Parameterization.GetPointer() << std::endl;
}
} // namespace itk
