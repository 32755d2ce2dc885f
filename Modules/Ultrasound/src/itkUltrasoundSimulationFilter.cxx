/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkUltrasoundSimulationFilter.h"

#include "itkIdentityTransform.h"
#include "itkSpineRegIO.h"

namespace itk
{
UltrasoundSimulationFilter::UltrasoundSimulationFilter()
{
  m_OutputOrigin.Fill(0.0);
  m_OutputDirection.SetIdentity();
  this->SetNumberOfRequiredInputs(1);
  this->SetNumberOfRequiredOutputs(3);
  this->SetNthOutput(0, this->MakeOutput(0));
  this->SetNthOutput(1, this->MakeOutput(1));
  this->SetNthOutput(2, this->MakeOutput(2));
}

ProcessObject::DataObjectPointer
UltrasoundSimulationFilter::MakeOutput(DataObjectPointerArraySizeType idx)
{
  if (idx == 2)
  {
    return LabelImageType::New().GetPointer();
  }
  return OutputImageType::New().GetPointer();
}

void
UltrasoundSimulationFilter::GenerateOutputInformation()
{
  SizeType      size = m_Size;
  PointType     origin = m_OutputOrigin;
  SpacingType   spacing = m_OutputSpacing;
  DirectionType direction = m_OutputDirection;
  if (m_ReferenceImage)
  {
    // A reader's output not yet read (the grid only, not the voxels).
    if (m_ReferenceImage->GetSource())
    {
      m_ReferenceImage->GetSource()->UpdateOutputInformation();
    }
    const auto region = m_ReferenceImage->GetLargestPossibleRegion();
    size = region.GetSize();
    m_ReferenceImage->TransformIndexToPhysicalPoint(region.GetIndex(), origin);
    spacing = m_ReferenceImage->GetSpacing();
    direction = m_ReferenceImage->GetDirection();
  }
  if (size[0] * size[1] * size[2] == 0)
  {
    itkExceptionMacro(<< "no output grid: set a reference image or a non-zero size");
  }
  OutputImageType::RegionType region;
  region.SetSize(size);
  for (unsigned i = 0; i < 3; ++i)
  {
    auto * out = dynamic_cast<ImageBase<3> *>(this->ProcessObject::GetOutput(i));
    out->SetLargestPossibleRegion(region);
    out->SetSpacing(spacing);
    out->SetOrigin(origin);
    out->SetDirection(direction);
  }
}

void
UltrasoundSimulationFilter::GenerateInputRequestedRegion()
{
  Superclass::GenerateInputRequestedRegion();
  auto * input = const_cast<CTImageType *>(this->GetInput());
  if (input)
  {
    input->SetRequestedRegionToLargestPossibleRegion();
  }
}

void
UltrasoundSimulationFilter::EnlargeOutputRequestedRegion(DataObject * output)
{
  // Scan lines cross the whole volume: always produce everything.
  Superclass::EnlargeOutputRequestedRegion(output);
  for (unsigned i = 0; i < 3; ++i)
  {
    this->ProcessObject::GetOutput(i)->SetRequestedRegionToLargestPossibleRegion();
  }
}

void
UltrasoundSimulationFilter::GenerateData()
{
  const CTImageType * ct = this->GetInput();
  spinereg::CheckImageIsUsable(ct, "CT");
  OutputImageType * refl = this->GetOutput(0);
  OutputImageType * mapped = this->GetOutput(1);
  LabelImageType *  label = this->GetLabelOutput();
  for (ImageBase<3> * o :
       { static_cast<ImageBase<3> *>(refl), static_cast<ImageBase<3> *>(mapped), static_cast<ImageBase<3> *>(label) })
  {
    o->SetBufferedRegion(o->GetRequestedRegion());
  }
  refl->Allocate();
  mapped->Allocate();
  label->Allocate();

  spinereg::UltrasoundSimulationKernel kernel;
  kernel.SetCT(ct);
  kernel.SetGridFromImage(refl);
  kernel.SetProbe(m_ProbeGeometry);
  kernel.SetParameters(m_SimulationParameters);
  // Not per output region: a voxel's reflection depends on the voxels before it along its scan
  // line (attenuation, occlusion), so the kernel threads over whole scan lines, not regions.
  kernel.SetMultiThreader(this->GetMultiThreader());
  kernel.Prepare();
  TransformType::ConstPointer t = m_Transform;
  if (!t)
  {
    t = IdentityTransform<double, 3>::New().GetPointer();
  }
  kernel.Run(t, refl->GetBufferPointer(), mapped->GetBufferPointer(), label->GetBufferPointer());
}

void
UltrasoundSimulationFilter::PrintSelf(std::ostream & os, Indent indent) const
{
  Superclass::PrintSelf(os, indent);
  os << indent << "Transform: " << (m_Transform ? m_Transform->GetNameOfClass() : "(identity)") << std::endl;
  os << indent << "ReferenceImage: " << m_ReferenceImage.GetPointer() << std::endl;
  os << indent << "Size: " << m_Size << std::endl;
  os << indent << "OutputOrigin: " << m_OutputOrigin << std::endl;
  os << indent << "OutputSpacing: " << m_OutputSpacing << std::endl;
  os << indent << "OutputDirection: " << m_OutputDirection << std::endl;
  os << indent << "Probe: "
     << (m_ProbeGeometry.Type == ProbeGeometryType::ProbeType::Linear ? "linear, beam " : "curvilinear, axis ")
     << (m_ProbeGeometry.Type == ProbeGeometryType::ProbeType::Linear ? m_ProbeGeometry.BeamDirection
                                                                      : m_ProbeGeometry.Axis)
     << std::endl;
  os << indent << "BoneGradientThreshold: " << m_SimulationParameters.BoneGradientThreshold << std::endl;
  os << indent << "LogCompression: " << m_SimulationParameters.LogCompression << std::endl;
}
} // namespace itk
