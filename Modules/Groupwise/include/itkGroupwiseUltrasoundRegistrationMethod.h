/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkGroupwiseUltrasoundRegistrationMethod_h
#define itkGroupwiseUltrasoundRegistrationMethod_h

#include "SpineRegGroupwiseExport.h"
#include "itkSpineRegGroupwiseRegistration.h"
#include "itkUltrasoundRigidRegistrationMethod.h"

namespace itk
{
/** \class GroupwiseUltrasoundRegistrationMethod
 * \brief Groupwise registration of a CT to a 3D ultrasound, one rigid block
 * per labelled vertebra with springs between neighbours (BCLC2, Gill 2009),
 * after the rigid LC2 registration, as an ITK process object:
 * RegisterUltrasoundGroupwise() with its inputs on the pipeline.
 *
 * Inputs: SetCT() (HU), SetUltrasound(), SetLabels() (one block per label)
 * and SetBeamDirection(), all required. Output 0: the rigid step's
 * transform (ultrasound world -> CT, the whole spine); each vertebra's
 * transform: GetVertebraTransform(label) (or GetResult().Vertebrae). Events
 * (the rigid step's and the groupwise levels'), abort and GetResult() as in
 * SpineRegistrationMethodBase.
 * \ingroup SpineRegGroupwise */
class SpineRegGroupwise_EXPORT GroupwiseUltrasoundRegistrationMethod : public UltrasoundRegistrationMethodBase
{
public:
  ITK_DISALLOW_COPY_AND_MOVE(GroupwiseUltrasoundRegistrationMethod);
  using Self = GroupwiseUltrasoundRegistrationMethod;
  using Superclass = UltrasoundRegistrationMethodBase;
  using Pointer = SmartPointer<Self>;
  using ConstPointer = SmartPointer<const Self>;
  itkNewMacro(Self);
  itkTypeMacro(GroupwiseUltrasoundRegistrationMethod, UltrasoundRegistrationMethodBase);

  /** RegisterUltrasoundGroupwise()'s options (Progress and Rigid.Progress,
   * when set, are called too) and, after Update(), its result. */
  spineregRegistrationOptionsMacro(spinereg::UltrasoundGroupwiseRegistrationOptions,
                                   spinereg::UltrasoundGroupwiseRegistrationResult);

  /** After Update(): the world -> CT transform of the vertebra with this
   * label; an ExceptionObject for a label without a block. */
  TransformType::Pointer
  GetVertebraTransform(int label) const;

protected:
  GroupwiseUltrasoundRegistrationMethod();
  ~GroupwiseUltrasoundRegistrationMethod() override = default;
  void
  GenerateData() override;
};
} // namespace itk

#endif
