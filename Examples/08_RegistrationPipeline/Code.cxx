/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
// Example 08: a registration as one stage of an ITK pipeline.
//
//   CT reader ----------------------------+---------------> ResampleImageFilter -> writer
//   X-ray readers -> XRayRegistrationMethod (observer) --^ (transform input)
//
// Nothing is updated by hand: the writer's Update() asks the resampler for
// its output, the resampler asks the registration method for its transform,
// and the method asks the readers for the CT and the X-rays. An observer on
// the method prints the optimiser's progress (ITK IterationEvent and
// ProgressEvent), and could stop it with AbortGenerateDataOn(). The output is
// the CT resampled into the X-rays' world (the patient on the table).
//
// Usage: Example08_RegistrationPipeline [caseDir] [ct_in_world.nii.gz]
#include "SpineRegExampleCase.h"
#include "itkXRayRegistrationMethod.h"

#include "itkCommand.h"
#include "itkImageFileReader.h"
#include "itkImageFileWriter.h"
#include "itkResampleImageFilter.h"

#include <iomanip>
#include <iostream>

using namespace spinereg_example;

namespace
{
// Prints one line per tenth of the evaluation budget (and the first iteration).
class ProgressPrinter : public itk::Command
{
public:
  ITK_DISALLOW_COPY_AND_MOVE(ProgressPrinter);
  using Self = ProgressPrinter;
  using Pointer = itk::SmartPointer<Self>;
  itkNewMacro(Self);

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
    const auto * method = static_cast<const itk::XRayRegistrationMethod *>(caller);
    const auto & r = method->GetLastProgressReport();
    if (m_Lines == 0 || r.Fraction >= 0.1 * m_Lines)
    {
      std::cout << "  " << std::setw(12) << std::left << r.Stage << std::right << std::setw(6) << r.Evaluations
                << " evaluations, best " << std::fixed << std::setprecision(4) << r.BestValue << ", "
                << std::setprecision(0) << 100.0 * method->GetProgress() << " % of the budget, " << std::setprecision(2)
                << r.Seconds << " s\n";
      ++m_Lines;
    }
  }

protected:
  ProgressPrinter() = default;

private:
  unsigned m_Lines{ 0 };
};
} // namespace

int
main(int argc, char * argv[])
{
  const std::string caseDir = argc > 1 ? argv[1] : "case";
  const std::string output = argc > 2 ? argv[2] : "ct_in_world.nii.gz";
  try
  {
    // The small synthetic case (see Example 02), unless caseDir holds one.
    if (!FileIsReadable(caseDir + "/ct.nii.gz"))
    {
      WritePhantomCase(caseDir, SmallPhantom(2));
    }

    // 1. Readers: nothing is read yet.
    auto ctReader = itk::ImageFileReader<CTImageType>::New();
    ctReader->SetFileName(caseDir + "/ct.nii.gz");
    auto labelReader = itk::ImageFileReader<LabelImageType>::New();
    labelReader->SetFileName(caseDir + "/labels.nii.gz");

    // 2. The registration method: CT, labels (level 0: the whole labelled
    //    spine) and one X-ray per view with its geometry.
    auto method = itk::XRayRegistrationMethod::New();
    method->SetCT(ctReader->GetOutput());
    method->SetLabels(labelReader->GetOutput());
    std::vector<itk::ImageFileReader<ProjectionImageType>::Pointer> xrayReaders;
    for (const std::string v : { "ap", "lat" })
    {
      auto reader = itk::ImageFileReader<ProjectionImageType>::New();
      reader->SetFileName(caseDir + "/xray_" + v + ".mha");
      method->SetXRay(static_cast<unsigned>(xrayReaders.size()),
                      reader->GetOutput(),
                      itk::XRayViewGeometry::ReadJSON(caseDir + "/view_" + v + ".json"));
      xrayReaders.push_back(reader);
    }
    method->SetMethod(XRayRegistrationMethodEnum::VGC);
    method->AddObserver(itk::IterationEvent(), ProgressPrinter::New());

    //    The start: the synthetic case's true pose displaced by 6 mm and 5
    //    degrees about its centre (in the operating room: the patient's
    //    position on the table).
    const CaseTruth truth = ReadCaseTruth(caseDir + "/truth.json");
    const double    deg = itk::Math::pi / 180.0;
    const auto      offset = MakeRigidTransform(truth.Global->GetCenter(), 3 * deg, -4 * deg, 3 * deg, 5.0, -3.0, 2.0);
    method->SetInitialTransform(ComposeRigid(truth.Global, offset));

    // 3. Resample the CT through the method's transform output, then write.
    auto resample = itk::ResampleImageFilter<CTImageType, CTImageType>::New();
    resample->SetInput(ctReader->GetOutput());
    resample->SetTransformInput(method->GetTransformOutput());
    resample->UseReferenceImageOn();
    resample->SetReferenceImage(ctReader->GetOutput());
    resample->SetDefaultPixelValue(-1000.0f);
    auto writer = itk::ImageFileWriter<CTImageType>::New();
    writer->SetInput(resample->GetOutput());
    writer->SetFileName(output);
    std::cout << "running the pipeline (VGC, AP + lateral):\n";
    writer->Update();

    // 4. The result, and its error per vertebra against the truth (RMS over
    //    the 8 corners of each vertebra's box).
    const auto & result = method->GetResult();
    std::cout << "registered in " << std::setprecision(2) << result.Seconds << " s, " << result.Evaluations
              << " evaluations; wrote " << output << "\n";
    double worst = 0.0;
    for (const auto & info : ComputeLabelInfo(labelReader->GetOutput()))
    {
      const double tre = VertebraTRE(info, truth.Global, method->GetTransform());
      std::cout << "  " << VertebraName(info.Label) << " TRE " << std::setprecision(2) << tre << " mm\n";
      worst = std::max(worst, tre);
    }
    if (worst < 2.0)
    {
      std::cout << "registered: every vertebra within 2 mm\n";
    }
  }
  catch (const itk::ExceptionObject & e)
  {
    std::cerr << "Example08_RegistrationPipeline: " << e.GetDescription() << std::endl;
    return 1;
  }
  return 0;
}
