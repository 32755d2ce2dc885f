/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkSpineRegistrationMethodBase_h
#define itkSpineRegistrationMethodBase_h

#include "SpineRegCoreExport.h"
#include "itkDataObjectDecorator.h"
#include "itkImage.h"
#include "itkProcessObject.h"
#include "itkTransform.h"
#include "itkSpineRegProgress.h"
#include "itkSpineRegTypes.h"
#include "itkXRayViewGeometry.h"

#include <vector>

/** In a SpineRegistrationMethodBase subclass (public section): the options
 * of its free function (SetOptions, GetOptions; their Progress, when set, is
 * called too) and the last Update()'s result (GetResult), with the members
 * m_Options and m_Result. */
#define spineregRegistrationOptionsMacro(OptionsT, ResultT)                                                            \
  using OptionsType = OptionsT;                                                                                        \
  using ResultType = ResultT;                                                                                          \
  void SetOptions(const OptionsType & options)                                                                         \
  {                                                                                                                    \
    m_Options = options;                                                                                               \
    this->Modified();                                                                                                  \
  }                                                                                                                    \
  const OptionsType & GetOptions() const                                                                               \
  {                                                                                                                    \
    return m_Options;                                                                                                  \
  }                                                                                                                    \
  const ResultType & GetResult() const                                                                                 \
  {                                                                                                                    \
    return m_Result;                                                                                                   \
  }                                                                                                                    \
                                                                                                                       \
protected:                                                                                                             \
  OptionsType m_Options;                                                                                               \
  ResultType  m_Result;                                                                                                \
                                                                                                                       \
public:

namespace itk
{
/** \class SpineRegistrationMethodBase
 * \brief What the registration methods of SpineReg (XRayRegistrationMethod,
 * UltrasoundRigidRegistrationMethod, GroupwiseUltrasoundRegistrationMethod,
 * GaussianRegistrationMethod) share as ITK pipeline objects.
 *
 * - Inputs are named (SetCT(), SetLabels(), ...; the subclasses name them) and
 *   updated on demand, so a lazy reader can feed them: Update() of the method
 *   reads what it needs.
 * - Output 0 is the result, a DataObjectDecorator of the rigid world -> CT
 *   transform (GetTransformOutput(), GetTransform()): connect it to
 *   ResampleImageFilter::SetTransformInput() and the resampler's Update()
 *   runs the registration first (the CT resampled into the intraoperative
 *   world). Until the first registration has run, the decorator holds the
 *   start (the initial transform, or the identity), which is what a
 *   downstream filter sees when it plans its requested region before the
 *   registration runs; the method requests every input whole (ProcessObject's
 *   default), so a reader shared with the resampler reads the whole CT. A
 *   required input left unset is an ExceptionObject at Update().
 * - During GenerateData() every optimiser iteration invokes an
 *   IterationEvent and a ProgressEvent (GetProgress(): the fraction of the
 *   evaluation budget spent; GetLastProgressReport(): stage, evaluations,
 *   best value, time).
 * - AbortGenerateDataOn() from an observer stops the registration at the
 *   next iteration: Update() throws ProcessAborted (after an AbortEvent) and
 *   the output keeps its previous transform.
 *
 * The free functions (RegisterXRay(), ...) remain the conveniences behind
 * each method; the method object holds their options (GetOptions()) and,
 * after Update(), their full result (GetResult()).
 * \ingroup SpineRegCore */
class SpineRegCore_EXPORT SpineRegistrationMethodBase : public ProcessObject
{
public:
  ITK_DISALLOW_COPY_AND_MOVE(SpineRegistrationMethodBase);
  using Self = SpineRegistrationMethodBase;
  using Superclass = ProcessObject;
  using Pointer = SmartPointer<Self>;
  using ConstPointer = SmartPointer<const Self>;
  itkTypeMacro(SpineRegistrationMethodBase, ProcessObject);

  using TransformType = spinereg::RigidTransformType;
  /** Output 0's type: the decorator ResampleImageFilter::SetTransformInput()
   * takes, holding a TransformType. */
  using DecoratedTransformType = DataObjectDecorator<Transform<double, 3, 3>>;
  using CTImageType = spinereg::CTImageType;
  using LabelImageType = spinereg::LabelImageType;
  using ProjectionImageType = spinereg::ProjectionImageType;
  using Vector3Type = Vector<double, 3>;

  /** The preoperative CT (HU), required. */
  void
  SetCT(const CTImageType * ct);
  const CTImageType *
  GetCT() const;

  /** The vertebra label map on the CT grid (required by some methods). */
  void
  SetLabels(const LabelImageType * labels);
  const LabelImageType *
  GetLabels() const;

  /** The start (world -> CT); null: the method's own default start. */
  itkSetConstObjectMacro(InitialTransform, TransformType);
  itkGetConstObjectMacro(InitialTransform, TransformType);

  /** The result's decorator (output 0) and the result's transform (null
   * before the first Update()). */
  DecoratedTransformType *
  GetTransformOutput();
  const TransformType *
  GetTransform() const;

  /** The last iteration's report (valid during and after Update()). */
  const spinereg::RegistrationProgress &
  GetLastProgressReport() const
  {
    return m_LastProgressReport;
  }

protected:
  SpineRegistrationMethodBase();
  ~SpineRegistrationMethodBase() override = default;
  void
  PrintSelf(std::ostream & os, Indent indent) const override;

  using Superclass::MakeOutput;
  DataObject::Pointer
  MakeOutput(DataObjectPointerArraySizeType idx) override;

  /** Before the first result: the start in output 0 (see the class comment). */
  void
  GenerateOutputInformation() override;

  /** The callback to give the options' Progress: it records the report,
   * calls `user` (the options' own callback, when set), invokes
   * IterationEvent and ProgressEvent, and throws ProcessAborted once
   * AbortGenerateData is on. */
  spinereg::RegistrationProgressCallback
  MakeProgressCallback(const spinereg::RegistrationProgressCallback & user);

  /** An exact copy (the same fixed and free parameters). */
  static TransformType::Pointer
  CopyTransform(const TransformType * t);

  /** Puts a copy of `t` in output 0 and sets the progress to 1. */
  void
  SetResultTransform(const TransformType * t);

  /** The X-ray methods' views: view i is the required input "XRay<i>" with
   * its geometry, set in index order (0..n-1). */
  void
  SetXRayInput(unsigned int i, const ProjectionImageType * xray, const XRayViewGeometry & view);
  /** Every view's X-ray (an ExceptionObject without a view). */
  std::vector<ProjectionImageType::ConstPointer>
  GetXRayInputs() const;
  const std::vector<XRayViewGeometry> &
  GetViews() const
  {
    return m_Views;
  }

private:
  bool                           m_HasResult{ false };
  std::vector<XRayViewGeometry>  m_Views;
  TransformType::ConstPointer    m_InitialTransform;
  spinereg::RegistrationProgress m_LastProgressReport;
};
} // namespace itk

#endif
