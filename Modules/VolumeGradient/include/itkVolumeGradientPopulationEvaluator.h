/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkVolumeGradientPopulationEvaluator_h
#define itkVolumeGradientPopulationEvaluator_h

#include "SpineRegVolumeGradientExport.h"
#include "itkPopulationEvaluator.h"
#include "itkVolumeGradientImageToImageMetric.h"

namespace itk
{
/** \class VolumeGradientPopulationEvaluator
 * \brief Evaluates the members on NumberOfWorkUnits threads through one
 * VolumeGradientImageToImageMetric's thread-safe EvaluateAt() (one work unit
 * per member): no metric clones, and the metric's parameters are not changed.
 *
 * For BestNeighborOptimizerv4 or CMA-ES on an initialised metric:
 * \code
 *   auto evaluator = VolumeGradientPopulationEvaluator::New();
 *   evaluator->SetMetric(metric);
 *   evaluator->SetNumberOfWorkUnits(4);
 *   optimizer->SetPopulationEvaluator(evaluator);
 * \endcode
 *
 * \ingroup SpineRegVolumeGradient
 */
class SpineRegVolumeGradient_EXPORT VolumeGradientPopulationEvaluator : public PopulationEvaluator
{
public:
  ITK_DISALLOW_COPY_AND_MOVE(VolumeGradientPopulationEvaluator);

  using Self = VolumeGradientPopulationEvaluator;
  using Superclass = PopulationEvaluator;
  using Pointer = SmartPointer<Self>;
  using ConstPointer = SmartPointer<const Self>;
  using MetricType = VolumeGradientImageToImageMetric;

  itkNewMacro(Self);
  itkTypeMacro(VolumeGradientPopulationEvaluator, PopulationEvaluator);

  /** The metric to evaluate (initialised by the caller). */
  itkSetConstObjectMacro(Metric, MetricType);
  itkGetConstObjectMacro(Metric, MetricType);

  /** Threads evaluating members at once (default: ITK's global default). */
  itkSetClampMacro(NumberOfWorkUnits, unsigned int, 1, 1024);
  itkGetConstMacro(NumberOfWorkUnits, unsigned int);

  void
  Evaluate(const PopulationType & population, ValuesType & values) override;

  unsigned int
  GetNumberOfParameters() const override;

  unsigned int
  GetNumberOfWorkers() const override
  {
    return m_NumberOfWorkUnits;
  }

protected:
  VolumeGradientPopulationEvaluator();
  ~VolumeGradientPopulationEvaluator() override = default;

  void
  PrintSelf(std::ostream & os, Indent indent) const override;

private:
  MetricType::ConstPointer m_Metric;
  unsigned int             m_NumberOfWorkUnits{ 1 };
};
} // namespace itk

#endif
