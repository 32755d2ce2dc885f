/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
// Example 01: render a DRR.
//
// A digitally reconstructed radiograph (DRR) is the X-ray that a CT would
// produce: for every detector pixel, the line integral of the attenuation
// coefficient along the ray from the X-ray source to that pixel. Every 2D/3D
// registration method in SpineReg compares such a model of the X-ray (or its
// gradients) with the real image, so this is where the story starts.
//
// Usage: Example01_RenderDRR [output.mha]
#include "itkDRRImageFilter.h"
#include "itkSpinePhantomGenerator.h"
#include "itkSpineRegIO.h"
#include "itkXRayViewGeometry.h"

#include <cmath>
#include <iostream>

int
main(int argc, char * argv[])
{
  const std::string output = argc > 1 ? argv[1] : "drr_ap.mha";
  try
  {
    // 1. A CT. Here it is SpineReg's synthetic lumbar spine (the "small" preset:
    //    2 mm voxels, generated in a fraction of a second); with a real CT you
    //    would read it with itk::spinereg::ReadImage<CTImageType>(file, "CT").
    //    Voxels hold Hounsfield units.
    auto phantom = itk::SpinePhantomGenerator::New();
    phantom->SetPreset(itk::SpinePhantomGenerator::SizePreset::Small);
    phantom->SetSeed(7);
    phantom->Update();
    itk::spinereg::CTImageType::Pointer ct = phantom->GetCT();
    std::cout << "CT: " << ct->GetLargestPossibleRegion().GetSize() << " voxels of " << ct->GetSpacing() << " mm\n";

    // 2. A view: where the source is and where the detector is. XRayViewGeometry
    //    describes any flat-panel geometry; FromCArm builds the usual one from a
    //    C-arm's source-isocentre and source-detector distances and gantry angle
    //    (0 = anterior-posterior). We centre the isocentre on the spine.
    itk::XRayViewGeometry::CArmParameters carm;
    carm.SourceToIsocenterDistance = 750.0;
    carm.SourceToDetectorDistance = 1200.0;
    carm.GantryAngleDegrees = 0.0;
    carm.DetectorSize = { { 128, 128 } };
    carm.DetectorSpacing.Fill(2.4);
    itk::ContinuousIndex<double, 3> centre;
    for (unsigned d = 0; d < 3; ++d)
    {
      centre[d] = 0.5 * (ct->GetLargestPossibleRegion().GetSize()[d] - 1);
    }
    ct->TransformContinuousIndexToPhysicalPoint(centre, carm.Isocenter);
    const auto view = itk::XRayViewGeometry::FromCArm(carm);

    // 3. The DRR filter. The CT goes in as it is (HU); the filter converts to
    //    attenuation mu = 0.02 (1 + HU/1000) per mm. Siddon's method follows
    //    each ray through every voxel it crosses, exactly; the trilinear method
    //    samples the ray at a fixed step. SetTransform (not used here) would
    //    place the CT: it maps X-ray world points to CT points.
    using DRRFilterType = itk::DRRImageFilter<itk::spinereg::CTImageType>;
    auto drr = DRRFilterType::New();
    drr->SetInput(ct);
    drr->SetView(view);
    drr->SetMethod(itk::DRRImageFilterEnums::Method::Siddon);
    drr->Update();
    itk::spinereg::ProjectionImageType::Pointer siddon = drr->GetOutput();
    siddon->DisconnectPipeline();

    drr->SetMethod(itk::DRRImageFilterEnums::Method::Trilinear);
    drr->SetStepLength(0.5);
    drr->Update();

    // 4. Look at the numbers: the largest line integral (through the vertebral
    //    bodies) and how closely the two methods agree.
    const float * a = siddon->GetBufferPointer();
    const float * b = drr->GetOutput()->GetBufferPointer();
    const size_t  n = siddon->GetBufferedRegion().GetNumberOfPixels();
    double        maximum = 0.0, worst = 0.0, sum = 0.0;
    for (size_t k = 0; k < n; ++k)
    {
      maximum = std::max(maximum, double(a[k]));
      worst = std::max(worst, std::abs(double(a[k]) - double(b[k])));
      sum += std::abs(double(a[k]) - double(b[k]));
    }
    // Siddon treats each voxel as a constant block, trilinear sampling blends
    // neighbours: along bone edges of these coarse 2 mm voxels single pixels
    // differ by several percent, while on average they agree closely.
    const double meanDifference = sum / n;
    std::cout << "largest line integral: " << maximum << "\n";
    std::cout << "Siddon-trilinear difference: mean " << 100.0 * meanDifference / maximum << " %, largest "
              << 100.0 * worst / maximum << " % of the range\n";
    if (meanDifference < 0.01 * maximum)
    {
      std::cout << "Siddon and trilinear agree\n";
    }

    // 5. Write it. The image has the view's size and pixel spacing; its 3D
    //    placement lives in the view, which we write beside it.
    itk::spinereg::WriteImageAtomic(siddon.GetPointer(), output);
    view.WriteJSON(output + ".view.json");
    std::cout << "wrote " << output << "\n";
  }
  catch (const itk::ExceptionObject & e)
  {
    std::cerr << "Example01_RenderDRR: " << e.GetDescription() << std::endl;
    return 1;
  }
  return 0;
}
