/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
// Example 03: simulate ultrasound from a CT.
//
// Ultrasound and CT do not look alike: ultrasound shows tissue interfaces
// (strong echoes where the acoustic impedance jumps, above all at bone), and
// nothing behind bone, which reflects everything. To compare the two, Gill
// (2009) simulates from the CT what ultrasound would see: each scan line is
// marched along the beam, reflections are computed from the CT gradient, the
// beam is attenuated at every interface and stops at bone. The simulation
// only needs the probe's beam direction and the ultrasound's grid.
// UltrasoundSimulationFilter does this for a CT seen through a transform.
//
// Usage: Example03_SimulateUltrasound [caseDir] [simulated.nii.gz]
#include "SpineRegExampleCase.h"
#include "itkUltrasoundSimulationFilter.h"

#include <cmath>
#include <iomanip>
#include <iostream>

using namespace spinereg_example;

namespace
{
// Correlation of the simulated reflection with the acquired ultrasound over
// the voxels where both exist (acquisition's field of view, CT overlap).
double
correlation(const UltrasoundImageType *          simulated,
            const itk::Image<unsigned char, 3> * classes,
            const UltrasoundImageType *          us)
{
  const float *         a = simulated->GetBufferPointer();
  const float *         b = us->GetBufferPointer();
  const unsigned char * c = classes->GetBufferPointer();
  const size_t          n = us->GetBufferedRegion().GetNumberOfPixels();
  double                sa = 0, sb = 0, saa = 0, sbb = 0, sab = 0, m = 0;
  for (size_t k = 0; k < n; ++k)
  {
    if (c[k] == 0 || b[k] <= 0.0f) // outside the CT or outside the field of view
    {
      continue;
    }
    sa += a[k];
    sb += b[k];
    saa += double(a[k]) * a[k];
    sbb += double(b[k]) * b[k];
    sab += double(a[k]) * b[k];
    m += 1;
  }
  const double va = saa - sa * sa / m, vb = sbb - sb * sb / m;
  return (m > 1 && va > 0 && vb > 0) ? (sab - sa * sb / m) / std::sqrt(va * vb) : 0.0;
}
} // namespace

int
main(int argc, char * argv[])
{
  const std::string caseDir = argc > 1 ? argv[1] : "case";
  const std::string output = argc > 2 ? argv[2] : "simulated_us.nii.gz";
  try
  {
    // 1. The data: the small synthetic case with its ultrasound. The phantom's
    //    ultrasound acquisition is its own model (speckle, a point spread
    //    function, attenuation, shadows from the analytic anatomy), not the
    //    simulation below, so their agreement means something.
    //    The probe: us.json holds the beam direction in the ultrasound's world
    //    (ReadUltrasoundCase, SpineRegExampleCase.h, reads it with the images).
    const UltrasoundCase data = ReadUltrasoundCase(caseDir, SmallPhantom(3));
    const auto &         ct = data.CT;
    const auto &         us = data.Ultrasound;
    const auto &         beam = data.Beam;
    const CaseTruth &    truth = data.Truth;
    std::cout << "ultrasound: " << us->GetLargestPossibleRegion().GetSize() << " voxels of " << us->GetSpacing()
              << " mm, beam " << beam << "\n";

    // 2. The simulation. The output grid is the ultrasound's (SetReferenceImage);
    //    the transform maps ultrasound world points to the CT, so the CT is
    //    resampled where the ultrasound saw it. Outputs: the log-compressed
    //    reflection R' (0), the mapped CT 1.36 HU - 1429 (1) and a class per
    //    voxel (2: outside, normal, bone interface, occluded).
    auto simulator = itk::UltrasoundSimulationFilter::New();
    simulator->SetInput(ct);
    simulator->SetReferenceImage(us);
    simulator->SetBeamDirection(beam);
    simulator->SetTransform(truth.Global);
    simulator->Update();
    UltrasoundImageType::Pointer reflection = simulator->GetReflectionOutput();
    reflection->DisconnectPipeline();
    itk::Image<unsigned char, 3>::Pointer classes = simulator->GetLabelOutput();
    classes->DisconnectPipeline();

    size_t count[4] = { 0, 0, 0, 0 };
    for (size_t k = 0; k < classes->GetBufferedRegion().GetNumberOfPixels(); ++k)
    {
      ++count[std::min<unsigned>(classes->GetBufferPointer()[k], 3)];
    }
    std::cout << "voxel classes: " << count[0] << " outside the CT, " << count[1] << " normal, " << count[2]
              << " bone interface, " << count[3] << " occluded (behind bone)\n";

    // 3. How does it compare with the acquisition? Correlate the simulated
    //    reflection with the ultrasound at the true pose and at poses displaced
    //    by 4 mm along each world axis. Ideally the bone echoes line up best at
    //    the truth; where they do not, the simulation's bone surface and the
    //    acquisition's disagree, and LC2 (example 04) inherits the offset.
    const double atTruth = correlation(reflection, classes, us);
    std::cout << std::fixed << std::setprecision(3) << "correlation with the ultrasound at the true pose: " << atTruth
              << "\n";
    int    best = -1;
    double bestValue = atTruth;
    for (unsigned axis = 0; axis < 3; ++axis)
    {
      double t[3] = { 0, 0, 0 };
      t[axis] = 4.0;
      auto shift = MakeRigidTransform(truth.Global->GetCenter(), 0, 0, 0, t[0], t[1], t[2]);
      auto displaced = ComposeRigid(truth.Global, shift);
      auto other = itk::UltrasoundSimulationFilter::New();
      other->SetInput(ct);
      other->SetReferenceImage(us);
      other->SetBeamDirection(beam);
      other->SetTransform(displaced);
      other->Update();
      const double c = correlation(other->GetReflectionOutput(), other->GetLabelOutput(), us);
      std::cout << "  displaced 4 mm along axis " << axis << ": " << c << "\n";
      if (c > bestValue)
      {
        best = static_cast<int>(axis);
        bestValue = c;
      }
    }
    std::cout << (best < 0
                    ? std::string("the true pose correlates best")
                    : "a pose displaced along axis " + std::to_string(best) + " correlates better than the truth")
              << "\n";
    // What the simulation must always do: find bone interfaces and shadow
    // the voxels behind them.
    if (count[2] > 0 && count[3] > count[2])
    {
      std::cout << "simulated bone interfaces with acoustic shadows behind them\n";
    }

    // 4. Write the simulation at the true pose, on the ultrasound's grid:
    //    open it beside us.nii.gz in any viewer.
    WriteImageAtomic(reflection.GetPointer(), output);
    std::cout << "wrote " << output << "\n";
  }
  catch (const std::exception & e)
  {
    std::cerr << "Example03_SimulateUltrasound: " << e.what() << std::endl;
    return 1;
  }
  return 0;
}
