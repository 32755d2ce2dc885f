/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkGroupwiseUltrasoundRegistrationMethod.h"

namespace itk
{
GroupwiseUltrasoundRegistrationMethod::GroupwiseUltrasoundRegistrationMethod()
{
  this->AddRequiredInputName("Labels");
}

void
GroupwiseUltrasoundRegistrationMethod::GenerateData()
{
  const auto * ct = this->GetCT();
  const auto * us = this->GetUltrasound();
  const auto * labels = this->GetLabels();
  OptionsType  options = m_Options;
  options.Progress = this->MakeProgressCallback(m_Options.Progress);
  options.Rigid.Progress = this->MakeProgressCallback(m_Options.Rigid.Progress);
  m_Result = spinereg::RegisterUltrasoundGroupwise(
    ct, us, this->GetBeamDirection(), labels, this->GetInitialTransform(), options);
  this->SetResultTransform(m_Result.Rigid);
}

SpineRegistrationMethodBase::TransformType::Pointer
GroupwiseUltrasoundRegistrationMethod::GetVertebraTransform(int label) const
{
  const int block = m_Result.Vertebrae ? m_Result.Vertebrae->GetBlockOfLabel(label) : -1;
  if (block < 0)
  {
    itkExceptionMacro(<< "no vertebra block with label " << label
                      << (m_Result.Vertebrae ? "" : " (call Update() first)"));
  }
  return CopyTransform(m_Result.Vertebrae->GetTransform(static_cast<unsigned int>(block)));
}
} // namespace itk
