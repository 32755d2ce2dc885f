/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
// What a user's own program does with the installed SpineReg: a phantom case
// and lazy pipelines (reader -> filter -> writer, nothing updated before the
// last stage), one of them a registration method observed through ITK's
// ProgressEvent whose transform output drives a ResampleImageFilter.
//   consumer WORK_DIR
#include "itkCommand.h"
#include "itkDRRImageFilter.h"
#include "itkGradientVolumeFilter.h"
#include "itkImageFileReader.h"
#include "itkImageFileWriter.h"
#include "itkSpineRegCaseTruth.h"
#include "itkSpineRegIO.h"
#include "itkSpineRegPhantomCase.h"
#include "itkResampleImageFilter.h"
#include "itkXRayRegistrationMethod.h"

#include <iostream>

int
main(int argc, char * argv[])
{
  if (argc != 2)
  {
    std::cerr << "usage: consumer WORK_DIR" << std::endl;
    return 2;
  }
  using namespace itk::spinereg;
  const std::string dir = std::string(argv[1]) + "/case";
  try
  {
    PhantomCaseOptions phantom;
    phantom.Preset = "small";
    phantom.Seed = 3;
    WritePhantomCase(dir, phantom);

    // reader -> DRRImageFilter -> writer: the writer's Update() runs all.
    auto reader = itk::ImageFileReader<CTImageType>::New();
    reader->SetFileName(dir + "/ct.nii.gz");
    auto drr = itk::DRRImageFilter<CTImageType>::New();
    drr->SetInput(reader->GetOutput());
    drr->SetView(itk::XRayViewGeometry::ReadJSON(dir + "/view_ap.json"));
    auto writer = itk::ImageFileWriter<ProjectionImageType>::New();
    writer->SetInput(drr->GetOutput());
    writer->SetFileName(std::string(argv[1]) + "/drr_ap.mha");
    writer->Update();

    // reader -> GradientVolumeFilter, updated as the last stage.
    auto reader2 = itk::ImageFileReader<CTImageType>::New();
    reader2->SetFileName(dir + "/ct.nii.gz");
    auto gradient = itk::GradientVolumeFilter::New();
    gradient->SetInput(reader2->GetOutput());
    gradient->Update();
    const auto voxels = gradient->GetGradientVolume()->Voxels.size(); // the significant gradient voxels

    // reader -> XRayRegistrationMethod (watched by an ITK observer) ->
    // ResampleImageFilter -> writer: the writer's Update() reads the CT and
    // the X-rays, registers from the true pose moved by 4 mm and resamples
    // the CT into the X-rays' world.
    const auto truth = ReadCaseTruth(dir + "/truth.json");
    auto       start = RigidTransformType::New();
    start->SetFixedParameters(truth.Global->GetFixedParameters());
    auto p = truth.Global->GetParameters();
    p[3] += 4.0;
    p[5] -= 3.0;
    start->SetParameters(p);
    auto ctReader = itk::ImageFileReader<CTImageType>::New();
    ctReader->SetFileName(dir + "/ct.nii.gz");
    auto method = itk::XRayRegistrationMethod::New();
    method->SetCT(ctReader->GetOutput());
    std::vector<itk::ImageFileReader<ProjectionImageType>::Pointer> xrayReaders;
    for (const std::string v : { "ap", "lat" })
    {
      xrayReaders.push_back(itk::ImageFileReader<ProjectionImageType>::New());
      xrayReaders.back()->SetFileName(dir + "/xray_" + v + ".mha");
      method->SetXRay(static_cast<unsigned>(xrayReaders.size() - 1),
                      xrayReaders.back()->GetOutput(),
                      itk::XRayViewGeometry::ReadJSON(dir + "/view_" + v + ".json"));
    }
    method->SetInitialTransform(start);
    size_t events = 0;
    auto   observer = itk::CStyleCommand::New();
    observer->SetClientData(&events);
    observer->SetCallback([](itk::Object *, const itk::EventObject &, void * data) { ++*static_cast<size_t *>(data); });
    method->AddObserver(itk::ProgressEvent(), observer);
    auto resample = itk::ResampleImageFilter<CTImageType, CTImageType>::New();
    resample->SetInput(ctReader->GetOutput());
    resample->SetTransformInput(method->GetTransformOutput());
    resample->UseReferenceImageOn();
    resample->SetReferenceImage(ctReader->GetOutput());
    resample->SetDefaultPixelValue(-1000.0f);
    auto ctWriter = itk::ImageFileWriter<CTImageType>::New();
    ctWriter->SetInput(resample->GetOutput());
    ctWriter->SetFileName(std::string(argv[1]) + "/ct_in_world.nii.gz");
    ctWriter->Update();
    const auto * result = method->GetTransform();
    const auto   centre = truth.Global->GetCenter();
    const double before = (start->TransformPoint(centre) - truth.Global->TransformPoint(centre)).GetNorm();
    const double after = (result->TransformPoint(centre) - truth.Global->TransformPoint(centre)).GetNorm();
    std::cout << "consumer: DRR written, " << voxels << " gradient voxels, registration " << before << " -> " << after
              << " mm at the centre, " << events << " progress events, " << method->GetResult().Evaluations
              << " evaluations, the CT resampled into the world" << std::endl;
    if (voxels == 0 || events == 0 || !(after < 1.0))
    {
      std::cerr << "consumer: FAILED" << std::endl;
      return 1;
    }
  }
  catch (const itk::ExceptionObject & e)
  {
    std::cerr << "consumer: " << e.GetDescription() << std::endl;
    return 1;
  }
  return 0;
}
