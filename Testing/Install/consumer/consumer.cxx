/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
// What a user's own program does with the installed SpineReg: a phantom case,
// lazy pipelines (reader -> filter -> writer, nothing updated before the last
// stage) and a registration observed through ITK's ProgressEvent.
//   consumer WORK_DIR
#include "itkCommand.h"
#include "itkDRRImageFilter.h"
#include "itkGradientVolumeFilter.h"
#include "itkImageFileReader.h"
#include "itkImageFileWriter.h"
#include "itkSpineRegCaseTruth.h"
#include "itkSpineRegIO.h"
#include "itkSpineRegPhantomCase.h"
#include "itkSpineRegXRayRegistration.h"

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

    // A registration from the true pose moved by 4 mm, watched by an ITK observer.
    const auto truth = ReadCaseTruth(dir + "/truth.json");
    auto       start = RigidTransformType::New();
    start->SetFixedParameters(truth.Global->GetFixedParameters());
    auto p = truth.Global->GetParameters();
    p[3] += 4.0;
    p[5] -= 3.0;
    start->SetParameters(p);
    std::vector<ProjectionImageType::ConstPointer> xrays;
    std::vector<itk::XRayViewGeometry>             views;
    for (const std::string v : { "ap", "lat" })
    {
      xrays.emplace_back(ReadImage<ProjectionImageType>(dir + "/xray_" + v + ".mha", "X-ray").GetPointer());
      views.push_back(itk::XRayViewGeometry::ReadJSON(dir + "/view_" + v + ".json"));
    }
    auto   reporter = RegistrationProgressReporter::New();
    size_t events = 0;
    auto   observer = itk::CStyleCommand::New();
    observer->SetClientData(&events);
    observer->SetCallback([](itk::Object *, const itk::EventObject &, void * data) { ++*static_cast<size_t *>(data); });
    reporter->AddObserver(itk::ProgressEvent(), observer);
    XRayRegistrationOptions options;
    options.Progress = reporter->GetCallback();
    const auto ct = ReadImage<CTImageType>(dir + "/ct.nii.gz", "CT");
    const auto result = RegisterXRay(
      ct, nullptr, 0, xrays, views, XRayRegistrationMethodEnum::VGC, XRayOptimizerEnum::BestNeighbor, start, options);
    const auto   centre = truth.Global->GetCenter();
    const double before = (start->TransformPoint(centre) - truth.Global->TransformPoint(centre)).GetNorm();
    const double after = (result.Transform->TransformPoint(centre) - truth.Global->TransformPoint(centre)).GetNorm();
    std::cout << "consumer: DRR written, " << voxels << " gradient voxels, registration " << before << " -> " << after
              << " mm at the centre, " << events << " progress events, " << result.Evaluations << " evaluations"
              << std::endl;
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
