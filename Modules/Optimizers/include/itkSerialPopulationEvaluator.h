/*=========================================================================
 *
 *  SpineReg: spine CT registration to X-ray and ultrasound, as ITK classes.
 *
 *=========================================================================*/
#ifndef itkSerialPopulationEvaluator_h
#define itkSerialPopulationEvaluator_h

#include "SpineRegOptimizersExport.h"
#include "itkObjectToObjectMetricBase.h"
#include "itkPopulationEvaluator.h"

namespace itk
{
/** \class SerialPopulationEvaluator
 * \brief Evaluates the members one after the other on one metric
 * (SetParameters then GetValue), in population order.
 *
 * The metric's parameters are left at the last member evaluated.
 *
 * \ingroup SpineRegOptimizers
 */
class SpineRegOptimizers_EXPORT SerialPopulationEvaluator : public PopulationEvaluator
{
public:
  ITK_DISALLOW_COPY_AND_MOVE(SerialPopulationEvaluator);

  using Self = SerialPopulationEvaluator;
  using Superclass = PopulationEvaluator;
  using Pointer = SmartPointer<Self>;
  using ConstPointer = SmartPointer<const Self>;
  using MetricType = ObjectToObjectMetricBase;

  itkNewMacro(Self);
  itkTypeMacro(SerialPopulationEvaluator, PopulationEvaluator);

  /** The metric to evaluate (initialised by the caller). */
  itkSetObjectMacro(Metric, MetricType);
  itkGetModifiableObjectMacro(Metric, MetricType);

  void
  Evaluate(const PopulationType & population, ValuesType & values) override;

  unsigned int
  GetNumberOfParameters() const override;

protected:
  SerialPopulationEvaluator() = default;
  ~SerialPopulationEvaluator() override = default;
  void
  PrintSelf(std::ostream & os, Indent indent) const override;

private:
  MetricType::Pointer m_Metric;
};
} // namespace itk

#endif
