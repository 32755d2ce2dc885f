/*=========================================================================
 *
 *  SpineReg: a metric with a closed-form cost, for the optimiser tests.
 *
 *=========================================================================*/
#ifndef itkSpineRegAnalyticCostMetric_h
#define itkSpineRegAnalyticCostMetric_h

#include "itkObjectToObjectMetricBase.h"

#include <functional>
#include <mutex>
#include <stdexcept>
#include <vector>

namespace itk
{
/** A metric whose value is a user function of the parameters; records the
 * points it was asked for. Not safe for concurrent SetParameters (like
 * real metrics): thread tests give each thread its own instance. Derivatives
 * are central finite differences (h = 1e-6). */
class AnalyticCostMetric : public ObjectToObjectMetricBase
{
public:
  ITK_DISALLOW_COPY_AND_MOVE(AnalyticCostMetric);
  using Self = AnalyticCostMetric;
  using Superclass = ObjectToObjectMetricBase;
  using Pointer = SmartPointer<Self>;
  itkNewMacro(Self);
  itkTypeMacro(AnalyticCostMetric, ObjectToObjectMetricBase);

  using CostType = std::function<double(const ParametersType &)>;

  void
  SetCost(const CostType & cost, unsigned int n)
  {
    m_Cost = cost;
    m_Parameters.SetSize(n);
    m_Parameters.Fill(0.0);
  }
  void
  SetRecordPoints(bool on)
  {
    m_Record = on;
  }
  const std::vector<ParametersType> &
  GetRecordedPoints() const
  {
    return m_Points;
  }
  SizeValueType
  GetNumberOfCalls() const
  {
    return m_Calls;
  }

  void
  Initialize() override
  {}
  MeasureType
  GetValue() const override
  {
    ++m_Calls;
    if (m_Record)
    {
      m_Points.push_back(m_Parameters);
    }
    return m_Cost(m_Parameters);
  }
  void
  GetDerivative(DerivativeType & d) const override
  {
    MeasureType v;
    this->GetValueAndDerivative(v, d);
  }
  void
  GetValueAndDerivative(MeasureType & value, DerivativeType & d) const override
  {
    value = m_Cost(m_Parameters);
    d.SetSize(m_Parameters.GetSize());
    ParametersType p = m_Parameters;
    for (unsigned int i = 0; i < p.GetSize(); ++i)
    {
      const double h = 1e-6;
      p[i] = m_Parameters[i] + h;
      const double fp = m_Cost(p);
      p[i] = m_Parameters[i] - h;
      const double fm = m_Cost(p);
      p[i] = m_Parameters[i];
      d[i] = -(fp - fm) / (2 * h); // v4 convention: derivative points downhill
    }
  }
  NumberOfParametersType
  GetNumberOfParameters() const override
  {
    return m_Parameters.GetSize();
  }
  NumberOfParametersType
  GetNumberOfLocalParameters() const override
  {
    return m_Parameters.GetSize();
  }
  void
  SetParameters(ParametersType & p) override
  {
    if (p.GetSize() != m_Parameters.GetSize())
    {
      itkExceptionMacro("Wrong number of parameters");
    }
    m_Parameters = p;
  }
  const ParametersType &
  GetParameters() const override
  {
    return m_Parameters;
  }
  bool
  HasLocalSupport() const override
  {
    return false;
  }
  void
  UpdateTransformParameters(const DerivativeType & d, ParametersValueType factor) override
  {
    for (unsigned int i = 0; i < m_Parameters.GetSize(); ++i)
    {
      m_Parameters[i] += factor * d[i];
    }
  }

protected:
  AnalyticCostMetric() = default;
  ~AnalyticCostMetric() override = default;
  /** A clone with the same cost and parameters (and no recorded points). */
  LightObject::Pointer
  InternalClone() const override
  {
    Pointer c = Self::New();
    c->m_Cost = m_Cost;
    c->m_Parameters = m_Parameters;
    return c.GetPointer();
  }

private:
  CostType                            m_Cost;
  ParametersType                      m_Parameters;
  bool                                m_Record{ false };
  mutable std::vector<ParametersType> m_Points;
  mutable SizeValueType               m_Calls{ 0 };
};
} // namespace itk

#endif
