/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkGaussianRegistrationMethod_h
#define itkGaussianRegistrationMethod_h

#include "SpineRegRadiativeGaussiansExport.h"
#include "itkRadiativeGaussianRegistration.h"
#include "itkSpineRegistrationMethodBase.h"

namespace itk
{
/** \class GaussianRegistrationMethod
 * \brief The radiative-Gaussian route (after Shen et al. 2025, RadGS-Reg) as
 * an ITK process object: one vertebra reconstructed as 3D Gaussians from
 * biplanar X-rays, then registered 3D/3D to the CT (RegisterGaussian()).
 *
 * Inputs: SetCT() (HU), SetLabels() with SetLevel() (the vertebra), and one
 * SetXRay(i, image, view) per view, all required. Output 0: the world -> CT
 * transform of the vertebra. Events, abort and GetResult() (with the
 * reconstruction) as in SpineRegistrationMethodBase. A prior fitted once
 * (PrepareGaussianVertebra()) goes in the options to skip the preoperative
 * fit in every Update().
 * \ingroup SpineRegRadiativeGaussians */
class SpineRegRadiativeGaussians_EXPORT GaussianRegistrationMethod : public SpineRegistrationMethodBase
{
public:
  ITK_DISALLOW_COPY_AND_MOVE(GaussianRegistrationMethod);
  using Self = GaussianRegistrationMethod;
  using Superclass = SpineRegistrationMethodBase;
  using Pointer = SmartPointer<Self>;
  using ConstPointer = SmartPointer<const Self>;
  itkNewMacro(Self);
  itkTypeMacro(GaussianRegistrationMethod, SpineRegistrationMethodBase);

  /** View i: its X-ray (input "XRay<i>") and geometry, set in index order. */
  void
  SetXRay(unsigned int i, const ProjectionImageType * xray, const XRayViewGeometry & view)
  {
    this->SetXRayInput(i, xray, view);
  }

  /** The vertebra's label (required, > 0). */
  itkSetMacro(Level, int);
  itkGetConstMacro(Level, int);

  /** RegisterGaussian()'s options and, after Update(), its result. */
  spineregRegistrationOptionsMacro(spinereg::GaussianRegistrationOptions, spinereg::GaussianRegistrationResult);

protected:
  GaussianRegistrationMethod();
  ~GaussianRegistrationMethod() override = default;
  void
  GenerateData() override;
  void
  PrintSelf(std::ostream & os, Indent indent) const override;

private:
  int m_Level{ 0 };
};
} // namespace itk

#endif
