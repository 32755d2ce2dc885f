/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkUltrasoundRigidRegistrationMethod_h
#define itkUltrasoundRigidRegistrationMethod_h

#include "SpineRegUltrasoundExport.h"
#include "itkSpineRegUltrasoundRegistration.h"
#include "itkSpineRegistrationMethodBase.h"

namespace itk
{
/** \class UltrasoundRegistrationMethodBase
 * \brief The inputs the ultrasound registration methods share: the CT
 * (SetCT(), HU), the 3D ultrasound (SetUltrasound(), 0 outside its field of
 * view), the labels (SetLabels()) and the probe's beam direction
 * (SetBeamDirection(), world). See SpineRegistrationMethodBase.
 * \ingroup SpineRegUltrasound */
class SpineRegUltrasound_EXPORT UltrasoundRegistrationMethodBase : public SpineRegistrationMethodBase
{
public:
  ITK_DISALLOW_COPY_AND_MOVE(UltrasoundRegistrationMethodBase);
  using Self = UltrasoundRegistrationMethodBase;
  using Superclass = SpineRegistrationMethodBase;
  using Pointer = SmartPointer<Self>;
  using ConstPointer = SmartPointer<const Self>;
  itkTypeMacro(UltrasoundRegistrationMethodBase, SpineRegistrationMethodBase);

  using UltrasoundImageType = spinereg::UltrasoundImageType;

  /** The 3D ultrasound (required). */
  void
  SetUltrasound(const UltrasoundImageType * us);
  const UltrasoundImageType *
  GetUltrasound() const;

  /** The beam direction (world, any length but zero; required). */
  itkSetMacro(BeamDirection, Vector3Type);
  itkGetConstMacro(BeamDirection, Vector3Type);

protected:
  UltrasoundRegistrationMethodBase();
  ~UltrasoundRegistrationMethodBase() override = default;
  void
  PrintSelf(std::ostream & os, Indent indent) const override;

private:
  Vector3Type m_BeamDirection{ 0.0 };
};

/** \class UltrasoundRigidRegistrationMethod
 * \brief Rigid registration of a CT to a 3D ultrasound by LC2 (CMA-ES; Wein
 * et al. 2008, Gill 2009) as an ITK process object:
 * RegisterUltrasoundRigid() with its inputs on the pipeline.
 *
 * Inputs as UltrasoundRegistrationMethodBase; the labels are optional (they
 * centre the pose and enable the wrong-level check). Output 0: the
 * ultrasound world -> CT transform. Events, abort and GetResult() as in
 * SpineRegistrationMethodBase.
 * \ingroup SpineRegUltrasound */
class SpineRegUltrasound_EXPORT UltrasoundRigidRegistrationMethod : public UltrasoundRegistrationMethodBase
{
public:
  ITK_DISALLOW_COPY_AND_MOVE(UltrasoundRigidRegistrationMethod);
  using Self = UltrasoundRigidRegistrationMethod;
  using Superclass = UltrasoundRegistrationMethodBase;
  using Pointer = SmartPointer<Self>;
  using ConstPointer = SmartPointer<const Self>;
  itkNewMacro(Self);
  itkTypeMacro(UltrasoundRigidRegistrationMethod, UltrasoundRegistrationMethodBase);

  /** RegisterUltrasoundRigid()'s options and, after Update(), its result. */
  spineregRegistrationOptionsMacro(spinereg::UltrasoundRigidRegistrationOptions,
                                   spinereg::UltrasoundRigidRegistrationResult);

protected:
  UltrasoundRigidRegistrationMethod() = default;
  ~UltrasoundRigidRegistrationMethod() override = default;
  void
  GenerateData() override;
};
} // namespace itk

#endif
