/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkGaussianRegistrationMethod.h"

namespace itk
{
GaussianRegistrationMethod::GaussianRegistrationMethod()
{
  this->AddRequiredInputName("Labels");
}

void
GaussianRegistrationMethod::GenerateData()
{
  const auto * ct = this->GetCT();
  const auto * labels = this->GetLabels();
  if (m_Level <= 0)
  {
    itkExceptionMacro(<< "no vertebra chosen (SetLevel with the vertebra's label)");
  }
  const auto  xrays = this->GetXRayInputs();
  OptionsType options = m_Options;
  options.Progress = this->MakeProgressCallback(m_Options.Progress);
  m_Result =
    spinereg::RegisterGaussian(ct, labels, m_Level, xrays, this->GetViews(), this->GetInitialTransform(), options);
  this->SetResultTransform(m_Result.Transform);
}

void
GaussianRegistrationMethod::PrintSelf(std::ostream & os, Indent indent) const
{
  Superclass::PrintSelf(os, indent);
  os << indent << "Level: " << m_Level << std::endl;
}
} // namespace itk
