/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkUltrasoundRigidRegistrationMethod.h"

namespace itk
{
UltrasoundRegistrationMethodBase::UltrasoundRegistrationMethodBase()
{
  this->AddRequiredInputName("Ultrasound");
}

void
UltrasoundRegistrationMethodBase::SetUltrasound(const UltrasoundImageType * us)
{
  this->SetInput("Ultrasound", const_cast<UltrasoundImageType *>(us));
}

const UltrasoundRegistrationMethodBase::UltrasoundImageType *
UltrasoundRegistrationMethodBase::GetUltrasound() const
{
  return static_cast<const UltrasoundImageType *>(this->ProcessObject::GetInput("Ultrasound"));
}

void
UltrasoundRigidRegistrationMethod::GenerateData()
{
  const auto * ct = this->GetCT();
  const auto * us = this->GetUltrasound();
  OptionsType  options = m_Options;
  options.Progress = this->MakeProgressCallback(m_Options.Progress);
  m_Result = spinereg::RegisterUltrasoundRigid(
    ct, us, this->GetBeamDirection(), this->GetLabels(), this->GetInitialTransform(), options);
  this->SetResultTransform(m_Result.Transform);
}

void
UltrasoundRegistrationMethodBase::PrintSelf(std::ostream & os, Indent indent) const
{
  Superclass::PrintSelf(os, indent);
  os << indent << "BeamDirection: " << m_BeamDirection << std::endl;
}
} // namespace itk
