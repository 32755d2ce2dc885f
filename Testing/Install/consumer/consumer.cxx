/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
// What a user's own program does with the installed SpineReg: a phantom case
// and lazy pipelines (reader -> filter(s) -> writer, nothing updated before
// the last stage; each output checked finite and not all zero), one of them
// a registration method observed through ITK's ProgressEvent whose transform
// output drives a ResampleImageFilter.
//   consumer WORK_DIR
#include "itkCommand.h"
#include "itkDRRImageFilter.h"
#include "itkGradientVolumeFilter.h"
#include "itkImageFileReader.h"
#include "itkImageFileWriter.h"
#include "itkRadiativeGaussianSource.h"
#include "itkSpineRegCaseTruth.h"
#include "itkSpineRegEvaluationCase.h"
#include "itkSpineRegIO.h"
#include "itkSpineRegPhantomCase.h"
#include "itkResampleImageFilter.h"
#include "itkUltrasoundAcquisitionSimulator.h"
#include "itkUltrasoundSimulationFilter.h"
#include "itkVolumeGradientRenderingFilter.h"
#include "itkXRayRegistrationMethod.h"


#include <cmath>
#include <iostream>

namespace
{
/** True when every pixel of the buffer is finite and one is not zero;
 * prints what it found. */
template <typename TImage>
bool
NonTrivial(const TImage * image, const char * what)
{
  const auto * p = image->GetBufferPointer();
  const size_t n = image->GetBufferedRegion().GetNumberOfPixels();
  size_t       nonZero = 0;
  bool         finite = n > 0;
  for (size_t k = 0; k < n; ++k)
  {
    finite = finite && std::isfinite(static_cast<double>(p[k]));
    nonZero += p[k] != 0 ? 1 : 0;
  }
  std::cout << "consumer: " << what << ": " << n << " pixels, " << nonZero << " non-zero"
            << (finite ? "" : ", NOT FINITE") << std::endl;
  return finite && nonZero > 0;
}
} // namespace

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

    bool       ok = NonTrivial(drr->GetOutput(), "reader -> DRRImageFilter -> writer");
    const auto truth = ReadCaseTruth(dir + "/truth.json");

    // reader -> GradientVolumeFilter -> (its GradientVolume output)
    // VolumeGradientRenderingFilter -> writer: the writer's Update() reads the
    // CT, builds the gradient volume and renders dI/di of the AP view.
    auto reader2 = itk::ImageFileReader<CTImageType>::New();
    reader2->SetFileName(dir + "/ct.nii.gz");
    auto gradient = itk::GradientVolumeFilter::New();
    gradient->SetInput(reader2->GetOutput());
    auto vgr = itk::VolumeGradientRenderingFilter::New();
    vgr->SetGradientVolume(gradient->GetGradientVolume());
    vgr->SetView(itk::XRayViewGeometry::ReadJSON(dir + "/view_ap.json"));
    vgr->SetTransform(truth.Global);
    auto vgrWriter = itk::ImageFileWriter<ProjectionImageType>::New();
    vgrWriter->SetInput(vgr->GetGradientU());
    vgrWriter->SetFileName(std::string(argv[1]) + "/vgr_u_ap.mha");
    vgrWriter->Update();
    const auto voxels = gradient->GetGradientVolume()->Voxels.size(); // the significant gradient voxels
    ok = NonTrivial(vgr->GetGradientU(), "reader -> GradientVolumeFilter -> VolumeGradientRenderingFilter -> writer") &&
         ok;

    // reader -> UltrasoundSimulationFilter (on the grid of the ultrasound,
    // a second reader not updated either) -> writer.
    WriteUltrasoundCase(dir, phantom);
    const auto beam = itk::spinereg::ReadCaseBeamDirection(dir);
    auto       reader3 = itk::ImageFileReader<CTImageType>::New();
    reader3->SetFileName(dir + "/ct.nii.gz");
    auto usReader = itk::ImageFileReader<UltrasoundImageType>::New();
    usReader->SetFileName(dir + "/us.nii.gz");
    auto simulation = itk::UltrasoundSimulationFilter::New();
    simulation->SetInput(reader3->GetOutput());
    simulation->SetReferenceImage(usReader->GetOutput());
    simulation->SetBeamDirection(beam);
    simulation->SetTransform(truth.Global);
    auto usWriter = itk::ImageFileWriter<UltrasoundImageType>::New();
    usWriter->SetInput(simulation->GetReflectionOutput());
    usWriter->SetFileName(std::string(argv[1]) + "/us_simulated.nii.gz");
    usWriter->Update();
    ok = NonTrivial(simulation->GetReflectionOutput(), "reader -> UltrasoundSimulationFilter -> writer") && ok;

    // RadiativeGaussianSource (three Gaussians, a 40^3 grid of 1.5 mm) -> writer.
    itk::RadiativeGaussianSet gaussians;
    for (int k = -1; k <= 1; ++k)
    {
      itk::RadiativeGaussianSet::Gaussian g;
      g.Density = 0.02;
      g.Center = { { 10.0 * k, 3.0 * k, -2.0 * k } };
      g.LogScale = { { std::log(4.0), std::log(2.5), std::log(6.0) } };
      gaussians.AddGaussian(g);
    }
    auto source = itk::RadiativeGaussianSource::New();
    source->SetGaussians(gaussians);
    itk::RadiativeGaussianSource::SizeType size;
    size.Fill(40);
    source->SetSize(size);
    itk::RadiativeGaussianSource::SpacingType spacing;
    spacing.Fill(1.5);
    source->SetSpacing(spacing);
    itk::RadiativeGaussianSource::PointType origin;
    origin.Fill(-29.25);
    source->SetOrigin(origin);
    auto gaussianWriter = itk::ImageFileWriter<itk::RadiativeGaussianSource::OutputImageType>::New();
    gaussianWriter->SetInput(source->GetOutput());
    gaussianWriter->SetFileName(std::string(argv[1]) + "/gaussians.nii.gz");
    gaussianWriter->Update();
    ok = NonTrivial(source->GetOutput(), "RadiativeGaussianSource -> writer") && ok;

    // reader -> XRayRegistrationMethod (watched by an ITK observer) ->
    // ResampleImageFilter -> writer: the writer's Update() reads the CT and
    // the X-rays, registers from the true pose moved by 4 mm and resamples
    // the CT into the X-rays' world.
    auto start = RigidTransformType::New();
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
    if (!ok || voxels == 0 || events == 0 || !(after < 1.0))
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
