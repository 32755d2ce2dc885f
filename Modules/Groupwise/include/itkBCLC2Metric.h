/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkBCLC2Metric_h
#define itkBCLC2Metric_h

#include "SpineRegGroupwiseExport.h"
#include "itkBiomechanicalConstraintTerm.h"
#include "itkGroupwiseLC2Metric.h"

namespace itk
{
/** \class BCLC2Metric
 * \brief Biomechanically constrained LC2 (Gill 2009, eq. 3.12),
 * BCLC2 = LC2 - sigma E, as a v4 metric to minimise: GetValue() = -LC2 + sigma E.
 *
 * A weighted sum of two metrics of the same parameters (the equivalent of
 * ObjectToObjectMultiMetricv4 with weights 1 and sigma, which needs image
 * metrics sharing one transform): the GroupwiseLC2Metric (-LC2 of the
 * recomposed CT's simulation) and the BiomechanicalConstraintTerm (E). Both
 * must hold the same VertebraRigidParameterization; SetParameters() sets it
 * once. The derivative is the same weighted sum (finite differences for LC2,
 * analytic for E), in ITK's v4 sign convention.
 *
 * Clone() gives an independent metric (a deep copy of the parameterization
 * shared by clones of both terms), for thread pools of metric clones.
 * \ingroup SpineRegGroupwise
 */
class SpineRegGroupwise_EXPORT BCLC2Metric : public ObjectToObjectMetricBase
{
public:
  ITK_DISALLOW_COPY_AND_MOVE(BCLC2Metric);

  using Self = BCLC2Metric;
  using Superclass = ObjectToObjectMetricBase;
  using Pointer = SmartPointer<Self>;
  using ConstPointer = SmartPointer<const Self>;

  itkNewMacro(Self);
  itkTypeMacro(BCLC2Metric, ObjectToObjectMetricBase);

  using MeasureType = Superclass::MeasureType;
  using DerivativeType = Superclass::DerivativeType;
  using ParametersType = Superclass::ParametersType;
  using NumberOfParametersType = Superclass::NumberOfParametersType;

  /** -LC2 of the recomposed CT. */
  itkSetObjectMacro(SimilarityMetric, GroupwiseLC2Metric);
  itkGetModifiableObjectMacro(SimilarityMetric, GroupwiseLC2Metric);
  /** E, the normalised spring energy. */
  itkSetObjectMacro(ConstraintTerm, BiomechanicalConstraintTerm);
  itkGetModifiableObjectMacro(ConstraintTerm, BiomechanicalConstraintTerm);
  /** sigma >= 0 (0: no biomechanical model). */
  itkSetMacro(Sigma, double);
  itkGetConstMacro(Sigma, double);

  /** Checks that both terms share one parameterization, initialises both; throws. */
  void
  Initialize() override;

  MeasureType
  GetValue() const override;
  void
  GetDerivative(DerivativeType & derivative) const override;
  void
  GetValueAndDerivative(MeasureType & value, DerivativeType & derivative) const override;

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

  /** LC2 and E of the last GetValue(). */
  itkGetConstMacro(LastLC2, double);
  itkGetConstMacro(LastEnergy, double);

protected:
  BCLC2Metric() = default;
  ~BCLC2Metric() override = default;
  LightObject::Pointer
  InternalClone() const override;
  void
  PrintSelf(std::ostream & os, Indent indent) const override;

private:
  void
  CheckReady() const;

  GroupwiseLC2Metric::Pointer          m_SimilarityMetric;
  BiomechanicalConstraintTerm::Pointer m_ConstraintTerm;
  double                               m_Sigma{ 1.0 };
  mutable double                       m_LastLC2{ 0.0 };
  mutable double                       m_LastEnergy{ 0.0 };
};
} // namespace itk

#endif
