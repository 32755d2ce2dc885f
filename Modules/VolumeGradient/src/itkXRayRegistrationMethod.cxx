/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkXRayRegistrationMethod.h"

namespace itk
{
void
XRayRegistrationMethod::GenerateData()
{
  const auto * ct = this->GetCT();
  const auto   xrays = this->GetXRayInputs();
  OptionsType  options = m_Options;
  options.Progress = this->MakeProgressCallback(m_Options.Progress);
  m_Result = spinereg::RegisterXRay(ct,
                                    this->GetLabels(),
                                    m_Level,
                                    xrays,
                                    this->GetViews(),
                                    m_Method,
                                    m_Optimizer,
                                    this->GetInitialTransform(),
                                    options);
  this->SetResultTransform(m_Result.Transform);
}

void
XRayRegistrationMethod::PrintSelf(std::ostream & os, Indent indent) const
{
  Superclass::PrintSelf(os, indent);
  os << indent << "Level: " << m_Level << std::endl;
  os << indent << "Method: " << spinereg::XRayRegistrationMethodToString(m_Method) << std::endl;
  os << indent << "Optimizer: " << spinereg::XRayOptimizerToString(m_Optimizer) << std::endl;
}
} // namespace itk
