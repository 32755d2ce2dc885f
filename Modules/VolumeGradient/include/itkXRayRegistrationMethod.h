/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkXRayRegistrationMethod_h
#define itkXRayRegistrationMethod_h

#include "SpineRegVolumeGradientExport.h"
#include "itkSpineRegXRayRegistration.h"
#include "itkSpineRegistrationMethodBase.h"

namespace itk
{
/** \class XRayRegistrationMethod
 * \brief Rigid 2D/3D registration of a CT (or one labelled vertebra) to one or
 * more X-ray views (VRT, VGR, VGC, NVGC; Wein et al. 2005) as an ITK process
 * object: RegisterXRay() with its inputs on the pipeline.
 *
 * Inputs: SetCT() (HU, required), SetLabels() and SetLevel() (optional: one
 * vertebra), and one SetXRay(i, image, view) per view (required, at least
 * one). Output 0: the world -> CT transform (GetTransform()). Observers get
 * an IterationEvent and a ProgressEvent per optimiser iteration;
 * AbortGenerateDataOn() stops it (see SpineRegistrationMethodBase). After
 * Update(), GetResult() holds RegisterXRay()'s full result (metric values,
 * evaluations, times, history, depth note).
 *
 * The CT is prepared (gradient volume) in every Update() after the CT,
 * labels, level, method or options changed; the free function
 * PrepareXRayCT() with RegisterXRay() reuses one preparation for many
 * registrations.
 * \ingroup SpineRegVolumeGradient */
class SpineRegVolumeGradient_EXPORT XRayRegistrationMethod : public SpineRegistrationMethodBase
{
public:
  ITK_DISALLOW_COPY_AND_MOVE(XRayRegistrationMethod);
  using Self = XRayRegistrationMethod;
  using Superclass = SpineRegistrationMethodBase;
  using Pointer = SmartPointer<Self>;
  using ConstPointer = SmartPointer<const Self>;
  itkNewMacro(Self);
  itkTypeMacro(XRayRegistrationMethod, SpineRegistrationMethodBase);

  using ProjectionImageType = spinereg::ProjectionImageType;
  using MethodType = spinereg::XRayRegistrationMethodEnum;
  using OptimizerType = spinereg::XRayOptimizerEnum;

  /** View i: its X-ray (input "XRay<i>") and geometry. Views are used in
   * index order; set 0..n-1. */
  void
  SetXRay(unsigned int i, const ProjectionImageType * xray, const XRayViewGeometry & view)
  {
    this->SetXRayInput(i, xray, view);
  }

  /** The vertebra label to register (0: every labelled voxel, or the whole CT without labels). */
  itkSetMacro(Level, int);
  itkGetConstMacro(Level, int);

  /** The method (default VGC) and the search (default best-neighbour). */
  itkSetEnumMacro(Method, MethodType);
  itkGetEnumMacro(Method, MethodType);
  itkSetEnumMacro(Optimizer, OptimizerType);
  itkGetEnumMacro(Optimizer, OptimizerType);

  /** RegisterXRay()'s options and, after Update(), its result. */
  spineregRegistrationOptionsMacro(spinereg::XRayRegistrationOptions, spinereg::XRayRegistrationResult);

protected:
  XRayRegistrationMethod() = default;
  ~XRayRegistrationMethod() override = default;
  void
  GenerateData() override;
  void
  PrintSelf(std::ostream & os, Indent indent) const override;

private:
  int           m_Level{ 0 };
  MethodType    m_Method{ MethodType::VGC };
  OptimizerType m_Optimizer{ OptimizerType::BestNeighbor };
};
} // namespace itk

#endif
