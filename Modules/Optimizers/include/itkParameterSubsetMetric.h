/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkParameterSubsetMetric_h
#define itkParameterSubsetMetric_h

#include "SpineRegOptimizersExport.h"
#include "itkObjectToObjectMetricBase.h"

#include <vector>

namespace itk
{
/** \class ParameterSubsetMetric
 * \brief A metric of some of another metric's parameters, the others held fixed.
 *
 * The wrapped metric sees the full vector: SetFullParameters() gives the
 * fixed values, SetActiveParameters() the indices this metric's parameters
 * stand for, in order. SetParameters(p) writes p into those places of the
 * full vector and passes it on; values and derivatives are the wrapped
 * metric's (the derivative restricted to the active indices). E.g. one
 * vertebra's 6 parameters of a groupwise metric of 6 n, for a search of that
 * vertebra alone with CMA-ES.
 *
 * Clone() clones the wrapped metric (ObjectToObjectMetricBase::Clone), so a
 * thread pool of independent clones works as for the wrapped metric.
 * \ingroup SpineRegOptimizers
 */
class SpineRegOptimizers_EXPORT ParameterSubsetMetric : public ObjectToObjectMetricBase
{
public:
  ITK_DISALLOW_COPY_AND_MOVE(ParameterSubsetMetric);

  using Self = ParameterSubsetMetric;
  using Superclass = ObjectToObjectMetricBase;
  using Pointer = SmartPointer<Self>;
  using ConstPointer = SmartPointer<const Self>;

  itkNewMacro(Self);
  itkTypeMacro(ParameterSubsetMetric, ObjectToObjectMetricBase);

  using MeasureType = Superclass::MeasureType;
  using DerivativeType = Superclass::DerivativeType;
  using ParametersType = Superclass::ParametersType;
  using NumberOfParametersType = Superclass::NumberOfParametersType;

  /** The wrapped metric (initialised by the caller, or by Initialize()). */
  itkSetObjectMacro(Metric, ObjectToObjectMetricBase);
  itkGetModifiableObjectMacro(Metric, ObjectToObjectMetricBase);

  /** The full parameter vector; the active entries are this metric's start. */
  void
  SetFullParameters(const ParametersType & full);
  const ParametersType &
  GetFullParameters() const
  {
    return m_Full;
  }
  /** The indices into the full vector of this metric's parameters (distinct,
   * in range; checked by Initialize()). */
  void
  SetActiveParameters(const std::vector<unsigned int> & indices);
  const std::vector<unsigned int> &
  GetActiveParameters() const
  {
    return m_Active;
  }

  /** Checks the set-up (a metric, a full vector of its size, valid distinct
   * indices) and puts the wrapped metric at the full vector; does not
   * initialise the wrapped metric. Throws an ExceptionObject. */
  void
  Initialize() override;

  MeasureType
  GetValue() const override;
  void
  GetDerivative(DerivativeType & derivative) const override;
  void
  GetValueAndDerivative(MeasureType & value, DerivativeType & derivative) const override;

  NumberOfParametersType
  GetNumberOfParameters() const override
  {
    return static_cast<NumberOfParametersType>(m_Active.size());
  }
  NumberOfParametersType
  GetNumberOfLocalParameters() const override
  {
    return GetNumberOfParameters();
  }
  /** Writes params into the active places of the full vector and sets it on the wrapped metric. */
  void
  SetParameters(ParametersType & params) override;
  const ParametersType &
  GetParameters() const override
  {
    return m_Subset;
  }
  bool
  HasLocalSupport() const override
  {
    return false;
  }
  void
  UpdateTransformParameters(const DerivativeType & derivative, ParametersValueType factor = 1.0) override;

protected:
  ParameterSubsetMetric() = default;
  ~ParameterSubsetMetric() override = default;
  LightObject::Pointer
  InternalClone() const override;
  void
  PrintSelf(std::ostream & os, Indent indent) const override;

private:
  void
  CheckReady() const;
  void
  PushToMetric();

  ObjectToObjectMetricBase::Pointer m_Metric;
  ParametersType                    m_Full;
  ParametersType                    m_Subset;
  std::vector<unsigned int>         m_Active;
  bool                              m_Ready{ false };
};
} // namespace itk

#endif
