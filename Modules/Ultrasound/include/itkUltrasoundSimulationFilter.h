/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkUltrasoundSimulationFilter_h
#define itkUltrasoundSimulationFilter_h

#include "SpineRegUltrasoundExport.h"
#include "itkImageToImageFilter.h"
#include "itkUltrasoundSimulationKernel.h"

namespace itk
{
/** \class UltrasoundSimulationFilter
 * \brief Simulates ultrasound reflections from a CT (Gill 2009, section 3.1).
 *
 * Input 0: a CT in Hounsfield units. The CT is resampled through the
 * transform (ultrasound physical point -> CT physical point, the registration
 * convention; identity by default) into the output grid, which is the grid of
 * the reference image (SetReferenceImage, typically the ultrasound volume) or
 * the explicitly set size/origin/spacing/direction. Scan lines are marched
 * along the probe's beam (linear probe: any direction; curvilinear: a fan from
 * an apex), see UltrasoundSimulationKernel for the formulas.
 *
 * Outputs (all on the output grid):
 * - 0 (GetReflectionOutput): the log-compressed simulated reflection R' in [0, 1];
 * - 1 (GetMappedCTOutput): the mapped CT p = 1.36 HU - 1429;
 * - 2 (GetLabelOutput): UltrasoundVoxelClass per voxel (0 outside / not
 *   overlapping the CT, 1 normal, 2 bone interface, 3 occluded).
 *
 * Multithreaded over the scan lines of each slice (the filter's
 * MultiThreader); results do not depend on the number of threads.
 *
 * \ingroup SpineRegUltrasound */
class SpineRegUltrasound_EXPORT UltrasoundSimulationFilter
  : public ImageToImageFilter<spinereg::CTImageType, spinereg::UltrasoundImageType>
{
public:
  ITK_DISALLOW_COPY_AND_MOVE(UltrasoundSimulationFilter);

  using Self = UltrasoundSimulationFilter;
  using Superclass = ImageToImageFilter<spinereg::CTImageType, spinereg::UltrasoundImageType>;
  using Pointer = SmartPointer<Self>;
  using ConstPointer = SmartPointer<const Self>;

  itkNewMacro(Self);
  itkTypeMacro(UltrasoundSimulationFilter, ImageToImageFilter);

  using CTImageType = spinereg::CTImageType;
  using OutputImageType = spinereg::UltrasoundImageType;
  using LabelImageType = Image<unsigned char, 3>;
  using TransformType = Transform<double, 3, 3>;
  using ProbeGeometryType = spinereg::UltrasoundProbeGeometry;
  using ParametersType = spinereg::UltrasoundSimulationParameters;
  using SizeType = OutputImageType::SizeType;
  using PointType = OutputImageType::PointType;
  using SpacingType = OutputImageType::SpacingType;
  using DirectionType = OutputImageType::DirectionType;

  /** Transform from the ultrasound (output) space to the CT space; null = identity. */
  itkSetConstObjectMacro(Transform, TransformType);
  itkGetConstObjectMacro(Transform, TransformType);

  /** If set, the output grid is this image's grid (overrides size/origin/spacing/direction).
   * A reader's output need not be updated: its header is read with this
   * filter's output information. */
  itkSetConstObjectMacro(ReferenceImage, ImageBase<3>);
  itkGetConstObjectMacro(ReferenceImage, ImageBase<3>);

  /** Output grid, used when no reference image is set. */
  itkSetMacro(Size, SizeType);
  itkGetConstReferenceMacro(Size, SizeType);
  itkSetMacro(OutputOrigin, PointType);
  itkGetConstReferenceMacro(OutputOrigin, PointType);
  itkSetMacro(OutputSpacing, SpacingType);
  itkGetConstReferenceMacro(OutputSpacing, SpacingType);
  itkSetMacro(OutputDirection, DirectionType);
  itkGetConstReferenceMacro(OutputDirection, DirectionType);

  /** Probe geometry, beam direction and simulation constants. */
  spineregUltrasoundSimulationSettingsMacro();

  OutputImageType *
  GetReflectionOutput()
  {
    return this->GetOutput(0);
  }
  OutputImageType *
  GetMappedCTOutput()
  {
    return this->GetOutput(1);
  }
  LabelImageType *
  GetLabelOutput()
  {
    return dynamic_cast<LabelImageType *>(this->ProcessObject::GetOutput(2));
  }

  using Superclass::MakeOutput;
  DataObjectPointer
  MakeOutput(DataObjectPointerArraySizeType idx) override;

protected:
  UltrasoundSimulationFilter();
  ~UltrasoundSimulationFilter() override = default;

  void
  GenerateOutputInformation() override;
  void
  GenerateInputRequestedRegion() override;
  void
  EnlargeOutputRequestedRegion(DataObject * output) override;
  void
  GenerateData() override;
  void
  PrintSelf(std::ostream & os, Indent indent) const override;

private:
  TransformType::ConstPointer m_Transform;
  ImageBase<3>::ConstPointer  m_ReferenceImage;
  SizeType                    m_Size{ { 0, 0, 0 } };
  PointType                   m_OutputOrigin;
  SpacingType                 m_OutputSpacing{ 1.0 };
  DirectionType               m_OutputDirection;
  ProbeGeometryType           m_ProbeGeometry;
  ParametersType              m_SimulationParameters;
};
} // namespace itk

#endif
