/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
// Example 07: plug a SpineReg metric into an ITK optimiser.
//
// SpineReg's metrics are ITK v4 metrics (ObjectToObjectMetricBase): they hold
// a transform, expose its parameters and return a value to minimise. Any v4
// optimiser can drive them, and any ITK observer can watch. Here the Volume
// Gradient Correlation metric of example 02 is driven by ITK's own
// PowellOptimizerv4 (a derivative-free direction-set search with line
// searches), coarse-to-fine, with an observer that prints every iteration.
//
// Usage: Example07_MetricInITKOptimizer [caseDir]
#include "SpineRegExampleCase.h"
#include "itkGradientVolumeFilter.h"
#include "itkVolumeGradientImageToImageMetric.h"

#include "itkCommand.h"
#include "itkPowellOptimizerv4.h"

#include <iomanip>
#include <iostream>

using namespace spinereg_example;
using OptimizerType = itk::PowellOptimizerv4<double>;
using MetricType = itk::VolumeGradientImageToImageMetric;

// An ITK observer: ITK optimisers invoke IterationEvent once per iteration;
// this command prints the iteration, the value and the metric's evaluation
// count (Powell's line searches evaluate the metric many times per iteration).
class IterationPrinter : public itk::Command
{
public:
  ITK_DISALLOW_COPY_AND_MOVE(IterationPrinter);
  using Self = IterationPrinter;
  using Superclass = itk::Command;
  using Pointer = itk::SmartPointer<Self>;
  itkNewMacro(Self);

  MetricType::Pointer Metric;

  void
  Execute(itk::Object * caller, const itk::EventObject & event) override
  {
    Execute(static_cast<const itk::Object *>(caller), event);
  }
  void
  Execute(const itk::Object * caller, const itk::EventObject & event) override
  {
    if (!itk::IterationEvent().CheckEvent(&event))
    {
      return;
    }
    const auto * optimizer = static_cast<const OptimizerType *>(caller);
    std::cout << "  iteration " << std::setw(3) << optimizer->GetCurrentIteration() << "  value " << std::fixed
              << std::setprecision(5) << std::setw(9) << optimizer->GetValue() << "  evaluations "
              << Metric->GetNumberOfEvaluations() << "\n";
  }

protected:
  IterationPrinter() = default;
};

int
main(int argc, char * argv[])
{
  const std::string caseDir = argc > 1 ? argv[1] : "case";
  try
  {
    // 1. The data, as in example 02.
    const XRayCase    data = ReadXRayCase(caseDir, SmallPhantom(7));
    const CaseTruth & truth = data.Truth;

    // 2. The CT's gradient volume: Sobel gradient of the bone-windowed
    //    attenuation, keeping the 5% strongest voxels inside the (dilated)
    //    spine mask. This is preprocessing, done once.
    auto gradients = itk::GradientVolumeFilter::New();
    gradients->SetInput(data.CT);
    gradients->SetWindowMinimum(150.0);
    gradients->SetWindowMaximum(1500.0);
    gradients->SetThresholdMode(itk::GradientVolumeFilter::ThresholdModeEnum::FractionOfVoxels);
    gradients->SetThresholdValue(0.05);
    gradients->SetMaskImage(data.Labels);
    gradients->SetMaskLabel(0); // every vertebra
    gradients->SetMaskDilationRadius(2);
    gradients->Update();
    std::cout << "gradient volume: " << gradients->GetGradientVolume()->Voxels.size() << " significant voxels\n";

    // 3. The transform the metric moves: world -> CT, rotating about the
    //    spine's centroid in the world; the start is the truth displaced by
    //    5 mm / 4 degrees.
    const auto   info = ComputeLabelInfo(data.Labels);
    const auto   centreWorld = SpineCentreInWorld(info, truth.Global);
    const double deg = itk::Math::pi / 180.0;
    auto         start =
      ComposeRigid(truth.Global, MakeRigidTransform(centreWorld, -3 * deg, 3 * deg, 2 * deg, 4.0, 3.0, -3.0));
    RigidTransformType::Pointer transform = ToRigidTransform(start, centreWorld);
    auto                        meanTRE = [&](const RigidTransformType * estimate) {
      double sum = 0.0;
      for (const auto & i : info)
      {
        sum += VertebraTRE(i, truth.Global, estimate) / info.size();
      }
      return sum;
    };
    const double startTRE = meanTRE(transform);

    // 4. Coarse to fine: the X-ray gradients are smoothed by 2 mm, then by
    //    0.75 mm. At each stage a fresh metric and a Powell optimiser. Scales
    //    tell the optimiser that one unit of an angle (rad) weighs as much as
    //    57 mm, so its unit step is one degree or one millimetre.
    MetricType::MeasureType   firstValue = 0.0, lastValue = 0.0;
    OptimizerType::ScalesType scales(6);
    for (unsigned k = 0; k < 3; ++k)
    {
      scales[k] = 180.0 / itk::Math::pi;
      scales[k + 3] = 1.0;
    }
    const double sigmaMM[2] = { 2.0, 0.75 }, stepLength[2] = { 4.0, 1.0 }, tolerance[2] = { 0.5, 0.05 };
    for (unsigned stage = 0; stage < 2; ++stage)
    {
      auto metric = MetricType::New();
      metric->SetGradientVolume(gradients->GetGradientVolume());
      metric->SetTransform(transform);
      metric->SetMode(MetricType::ModeEnum::VGC);
      metric->SetXRaySmoothingSigma(sigmaMM[stage] / data.Views[0].GetSpacing()[0]); // in pixels
      for (size_t v = 0; v < data.Views.size(); ++v)
      {
        metric->AddView(data.Views[v], data.XRays[v]);
      }
      metric->Initialize();
      if (stage == 0)
      {
        firstValue = metric->GetValue();
      }

      auto optimizer = OptimizerType::New();
      optimizer->SetMetric(metric);
      optimizer->SetScales(scales);
      optimizer->SetStepLength(stepLength[stage]);
      optimizer->SetStepTolerance(tolerance[stage]);
      optimizer->SetValueTolerance(1e-6);
      optimizer->SetMaximumIteration(50);
      optimizer->SetMaximumLineIteration(12);
      auto printer = IterationPrinter::New();
      printer->Metric = metric;
      optimizer->AddObserver(itk::IterationEvent(), printer);
      std::cout << "stage " << stage + 1 << ": X-ray smoothing " << sigmaMM[stage] << " mm, initial value "
                << std::setprecision(5) << metric->GetValue() << "\n";
      optimizer->StartOptimization();
      // Powell leaves the transform at its last line-search point; put it at
      // the best position found.
      transform->SetParameters(optimizer->GetCurrentPosition());
      lastValue = metric->GetValue();
      std::cout << "stage " << stage + 1 << " done: " << optimizer->GetStopConditionDescription() << "\n";
    }

    // 5. The outcome.
    const double finalTRE = meanTRE(transform);
    std::cout << std::setprecision(3) << "metric " << firstValue << " -> " << lastValue << "; mean TRE " << startTRE
              << " mm -> " << finalTRE << " mm\n";
    if (lastValue < firstValue && finalTRE < startTRE)
    {
      std::cout << "Powell improved the metric and the TRE\n";
    }
  }
  catch (const itk::ExceptionObject & e)
  {
    std::cerr << "Example07_MetricInITKOptimizer: " << e.GetDescription() << std::endl;
    return 1;
  }
  return 0;
}
