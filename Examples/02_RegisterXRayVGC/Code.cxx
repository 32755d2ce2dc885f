/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
// Example 02: register a CT to two X-rays with Volume Gradient Correlation.
//
// Biplanar 2D/3D registration finds the rigid pose of the patient's CT that
// explains two X-rays taken from known views (here anterior-posterior and
// lateral). Volume Gradient Correlation (VGC, Wein et al. 2005) never renders
// a DRR: it keeps the few percent of CT voxels with the strongest 3D gradient,
// projects each one onto each detector and correlates its projected gradient
// with the X-ray's 2D gradient there. That makes one evaluation cost about as
// much as projecting a few thousand points, so the best-neighbour search can
// afford hundreds of them.
//
// Usage: Example02_RegisterXRayVGC [caseDir] [result.tfm]
#include "SpineRegExampleCase.h"
#include "itkSpineRegXRayRegistration.h"

#include <iomanip>
#include <iostream>

using namespace spinereg_example;

int
main(int argc, char * argv[])
{
  const std::string caseDir = argc > 1 ? argv[1] : "case";
  const std::string output = argc > 2 ? argv[2] : "xray_vgc.tfm";
  try
  {
    // 1. The data. A case directory holds what `spinereg phantom` writes: the
    //    CT (HU), its vertebra labels, two X-rays with their view geometries
    //    (view_*.json) and, for a synthetic case, the ground truth. We write
    //    the small synthetic case (2 mm CT, 96x96 detectors); with your own
    //    data you would point caseDir at it instead. The X-rays are simulated
    //    from the analytic anatomy with a polychromatic spectrum, scatter and
    //    noise, not with the DRR model the registration uses.
    //    (ReadXRayCase, SpineRegExampleCase.h, reads these files.)
    const XRayCase    data = ReadXRayCase(caseDir, SmallPhantom(2));
    const CaseTruth & truth = data.Truth;

    // 2. A start. Every pose in SpineReg maps a point of the X-ray world to the
    //    CT (p_ct = T(p_world)). In the operating room the start comes from the
    //    patient's position on the table; here we take the true pose and
    //    displace it by 6 mm and 5 degrees, about the centre of the spine.
    const auto   info = ComputeLabelInfo(data.Labels);
    const auto   centreWorld = SpineCentreInWorld(info, truth.Global);
    const double deg = itk::Math::pi / 180.0;
    auto         offset = MakeRigidTransform(centreWorld, 3 * deg, -4 * deg, 3 * deg, 5.0, -3.0, 2.0);
    auto         start = ComposeRigid(truth.Global, offset);

    // The error we report is the protocol's target registration error (TRE):
    // for each vertebra, the RMS distance over the 8 corners of its bounding
    // box between where the estimate and the truth put them.
    auto vertebraTRE = [&](const RigidTransformType * estimate) {
      std::vector<double> tre;
      for (const auto & i : info)
      {
        tre.push_back(VertebraTRE(i, TruePose(truth, i.Label), estimate));
      }
      return tre;
    };

    // 3. Register. RegisterXRay builds the gradient volume (Sobel gradient of
    //    the bone-windowed attenuation, 5% strongest voxels of the dilated
    //    spine mask), then runs a coarse-to-fine best-neighbour search on the
    //    VGC metric of both views. Level 0 = the whole labelled spine.
    XRayRegistrationOptions options; // the defaults the evaluation uses
    const auto              result = RegisterXRay(data.CT,
                                     data.Labels,
                                     0,
                                     data.XRays,
                                     data.Views,
                                     XRayRegistrationMethodEnum::VGC,
                                     XRayOptimizerEnum::BestNeighbor,
                                     start,
                                     options);
    std::cout << "VGC: " << result.NumberOfSignificantVoxels << " significant voxels, " << result.Evaluations
              << " evaluations in " << std::setprecision(3) << result.Seconds << " s (" << result.PreprocessingSeconds
              << " s building the gradient volume)\n";
    std::cout << "metric (negated VGC, lower is better): " << result.MetricInitial << " -> " << result.MetricFinal
              << "; stop: " << result.StopReason << "\n";

    // 4. How well did it do?
    const auto before = vertebraTRE(start);
    const auto after = vertebraTRE(result.Transform);
    double     worst = 0.0;
    std::cout << "vertebra  TRE start (mm)  TRE registered (mm)\n";
    for (size_t k = 0; k < info.size(); ++k)
    {
      std::cout << "  " << std::left << std::setw(8) << VertebraName(info[k].Label) << std::right << std::fixed
                << std::setprecision(2) << std::setw(14) << before[k] << std::setw(21) << after[k] << "\n";
      worst = std::max(worst, after[k]);
    }
    if (worst < 2.0)
    {
      std::cout << "registered: every vertebra within 2 mm\n";
    }

    // 5. Keep the result: an ITK transform file that maps X-ray world points
    //    to the CT, so itk::ResampleImageFilter (or 3D Slicer) can apply it.
    WriteTransformAtomic(result.Transform, output);
    std::cout << "wrote " << output << "\n";
  }
  catch (const itk::ExceptionObject & e)
  {
    std::cerr << "Example02_RegisterXRayVGC: " << e.GetDescription() << std::endl;
    return 1;
  }
  return 0;
}
