/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkVertebraBlockMetricBase_h
#define itkVertebraBlockMetricBase_h

#include "SpineRegGroupwiseExport.h"
#include "itkObjectToObjectMetricBase.h"
#include "itkVertebraRigidParameterization.h"

namespace itk
{
/** \class VertebraBlockMetricBase
 * \brief The v4 parameter plumbing of a metric whose parameters are the 6 n
 * block parameters of a VertebraRigidParameterization (GroupwiseLC2Metric,
 * BiomechanicalConstraintTerm): the parameters are the parameterisation's
 * (shared, not copied, so metrics that hold the same parameterisation see the
 * same pose), there is no local support, and UpdateTransformParameters adds
 * factor times the derivative to them. Set/Get/Update throw an
 * ExceptionObject naming the class when no parameterisation is set;
 * GetNumberOfParameters() is then 0.
 * \ingroup SpineRegGroupwise */
class SpineRegGroupwise_EXPORT VertebraBlockMetricBase : public ObjectToObjectMetricBase
{
public:
  ITK_DISALLOW_COPY_AND_MOVE(VertebraBlockMetricBase);

  using Self = VertebraBlockMetricBase;
  using Superclass = ObjectToObjectMetricBase;
  using Pointer = SmartPointer<Self>;
  using ConstPointer = SmartPointer<const Self>;
  itkTypeMacro(VertebraBlockMetricBase, ObjectToObjectMetricBase);

  using DerivativeType = Superclass::DerivativeType;
  using ParametersType = Superclass::ParametersType;
  using ParametersValueType = Superclass::ParametersValueType;
  using NumberOfParametersType = Superclass::NumberOfParametersType;

  /** The blocks (world -> CT per vertebra); their parameters are the metric's. */
  itkSetObjectMacro(Parameterization, VertebraRigidParameterization);
  itkGetModifiableObjectMacro(Parameterization, VertebraRigidParameterization);

  NumberOfParametersType
  GetNumberOfParameters() const override;
  NumberOfParametersType
  GetNumberOfLocalParameters() const override
  {
    return GetNumberOfParameters();
  }
  void
  SetParameters(ParametersType & params) override;
  const ParametersType &
  GetParameters() const override;
  bool
  HasLocalSupport() const override
  {
    return false;
  }
  void
  UpdateTransformParameters(const DerivativeType & derivative, ParametersValueType factor = 1.0) override;

protected:
  VertebraBlockMetricBase() = default;
  ~VertebraBlockMetricBase() override = default;
  void
  PrintSelf(std::ostream & os, Indent indent) const override;
  /** The parameterisation, or an ExceptionObject naming the class. */
  VertebraRigidParameterization *
  GetParameterizationOrThrow() const;

  VertebraRigidParameterization::Pointer m_Parameterization;
};
} // namespace itk

#endif
