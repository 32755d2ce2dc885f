/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkSpineRegistrationMethodBase.h"

namespace itk
{
SpineRegistrationMethodBase::SpineRegistrationMethodBase()
{
  this->SetNumberOfRequiredOutputs(1);
  this->SetNthOutput(0, this->MakeOutput(0));
  this->AddRequiredInputName("CT");
  this->AddOptionalInputName("Labels");
}

void
SpineRegistrationMethodBase::SetCT(const CTImageType * ct)
{
  this->SetInput("CT", const_cast<CTImageType *>(ct));
}

const SpineRegistrationMethodBase::CTImageType *
SpineRegistrationMethodBase::GetCT() const
{
  return itkDynamicCastInDebugMode<const CTImageType *>(this->GetInput("CT"));
}

void
SpineRegistrationMethodBase::SetLabels(const LabelImageType * labels)
{
  this->SetInput("Labels", const_cast<LabelImageType *>(labels));
}

const SpineRegistrationMethodBase::LabelImageType *
SpineRegistrationMethodBase::GetLabels() const
{
  return itkDynamicCastInDebugMode<const LabelImageType *>(this->GetInput("Labels"));
}

DataObject::Pointer
SpineRegistrationMethodBase::MakeOutput(DataObjectPointerArraySizeType)
{
  auto output = DecoratedTransformType::New();
  output->Set(TransformType::New()); // the identity until there is a start or a result
  return output.GetPointer();
}

void
SpineRegistrationMethodBase::GenerateOutputInformation()
{
  Superclass::GenerateOutputInformation();
  if (!m_HasResult && m_InitialTransform)
  {
    this->GetTransformOutput()->Set(CopyTransform(m_InitialTransform));
  }
}

SpineRegistrationMethodBase::DecoratedTransformType *
SpineRegistrationMethodBase::GetTransformOutput()
{
  return static_cast<DecoratedTransformType *>(this->ProcessObject::GetOutput(0));
}

const SpineRegistrationMethodBase::TransformType *
SpineRegistrationMethodBase::GetTransform() const
{
  const auto * out = static_cast<const DecoratedTransformType *>(this->ProcessObject::GetOutput(0));
  return m_HasResult && out ? dynamic_cast<const TransformType *>(out->Get()) : nullptr;
}

spinereg::RegistrationProgressCallback
SpineRegistrationMethodBase::MakeProgressCallback(const spinereg::RegistrationProgressCallback & user)
{
  this->UpdateProgress(0.0f);
  return [this, user](const spinereg::RegistrationProgress & p) {
    m_LastProgressReport = p;
    if (user)
    {
      user(p);
    }
    this->InvokeEvent(IterationEvent());
    this->UpdateProgress(static_cast<float>(p.Fraction));
    if (this->GetAbortGenerateData())
    {
      ProcessAborted e(__FILE__, __LINE__);
      e.SetDescription(std::string(this->GetNameOfClass()) + ": registration aborted by the user (" + p.Stage + ", " +
                       std::to_string(p.Evaluations) + " evaluations)");
      throw e;
    }
  };
}

SpineRegistrationMethodBase::TransformType::Pointer
SpineRegistrationMethodBase::CopyTransform(const TransformType * t)
{
  auto copy = TransformType::New();
  copy->SetFixedParameters(t->GetFixedParameters());
  copy->SetParameters(t->GetParameters());
  return copy;
}

void
SpineRegistrationMethodBase::SetResultTransform(const TransformType * t)
{
  if (!t)
  {
    itkExceptionMacro(<< "the registration returned no transform");
  }
  this->GetTransformOutput()->Set(CopyTransform(t));
  m_HasResult = true;
  this->UpdateProgress(1.0f);
}

void
SpineRegistrationMethodBase::SetXRayInput(unsigned int                i,
                                          const ProjectionImageType * xray,
                                          const XRayViewGeometry &    view)
{
  if (i > m_Views.size())
  {
    itkExceptionMacro(<< "SetXRay: set the views in order (view " << i << " before view " << m_Views.size() << ")");
  }
  if (i == m_Views.size())
  {
    m_Views.push_back(view);
  }
  else
  {
    m_Views[i] = view;
  }
  const std::string name = "XRay" + std::to_string(i);
  this->AddRequiredInputName(name);
  this->SetInput(name, const_cast<ProjectionImageType *>(xray));
}

std::vector<SpineRegistrationMethodBase::ProjectionImageType::ConstPointer>
SpineRegistrationMethodBase::GetXRayInputs() const
{
  if (m_Views.empty())
  {
    itkExceptionMacro(<< "no X-ray view set (SetXRay)");
  }
  std::vector<ProjectionImageType::ConstPointer> xrays;
  for (size_t i = 0; i < m_Views.size(); ++i)
  {
    const std::string name = "XRay" + std::to_string(i);
    xrays.emplace_back(static_cast<const ProjectionImageType *>(this->ProcessObject::GetInput(name)));
  }
  return xrays;
}

void
SpineRegistrationMethodBase::PrintSelf(std::ostream & os, Indent indent) const
{
  Superclass::PrintSelf(os, indent);
  os << indent << "Views: " << m_Views.size() << std::endl;
  os << indent << "InitialTransform: " << (m_InitialTransform ? "set" : "none") << std::endl;
  os << indent << "Last progress: " << m_LastProgressReport.Stage << ", " << m_LastProgressReport.Evaluations
     << " evaluations, best " << m_LastProgressReport.BestValue << std::endl;
}
} // namespace itk
