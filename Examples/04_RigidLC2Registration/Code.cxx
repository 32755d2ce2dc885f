/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
// Example 04: rigid CT-to-ultrasound registration with LC2.
//
// Linear Correlation of Linear Combination (LC2, Wein 2008; Gill 2009 for the
// spine) asks how well the ultrasound U can be written, voxel by voxel, as
// alpha p + beta R' + gamma: a linear combination of the mapped CT p and the
// simulated reflection R' of example 03. alpha, beta and gamma are fitted by
// least squares at every evaluation, so LC2 = 1 - residual / variance is
// invariant to the unknown gain and contrast of the scanner. Rigid
// registration searches the 6 pose parameters that maximise it (SpineReg
// minimises -LC2), coarse grid first.
//
// This example reports what the method gets on the phantom, honestly: the
// metric always improves, but on this data the LC2 optimum need not be at the
// true pose (see the printed TRE).
//
// Usage: Example04_RigidLC2Registration [caseDir] [result.tfm]
#include "SpineRegExampleCase.h"
#include "itkSpineRegUltrasoundRegistration.h"

#include <iomanip>
#include <iostream>

using namespace spinereg_example;

int
main(int argc, char * argv[])
{
  const std::string caseDir = argc > 1 ? argv[1] : "case";
  const std::string output = argc > 2 ? argv[2] : "us_rigid.tfm";
  try
  {
    // 1. The data: CT, labels, 3D ultrasound and its beam direction, truth.
    const UltrasoundCase data = ReadUltrasoundCase(caseDir, SmallPhantom(4));
    const CaseTruth &    truth = data.Truth;

    // 2. A start 5 mm / 4 degrees away from the truth, about the spine's centre.
    const auto   info = ComputeLabelInfo(data.Labels);
    const auto   centreWorld = SpineCentreInWorld(info, truth.Global);
    const double deg = itk::Math::pi / 180.0;
    auto         start =
      ComposeRigid(truth.Global, MakeRigidTransform(centreWorld, 2 * deg, 4 * deg, -3 * deg, -4.0, 3.0, 2.0));
    auto meanTRE = [&](const RigidTransformType * estimate) {
      double sum = 0.0;
      for (const auto & i : info)
      {
        sum += VertebraTRE(i, truth.Global, estimate) / info.size();
      }
      return sum;
    };

    // 3. Register with the module's defaults: coarse-to-fine evaluation grids,
    //    a seeded optimiser (the run is reproducible) and the Gill 2009
    //    simulation constants; the stop reason names the optimiser. The labels only give the rotation
    //    centre (the spine's centroid).
    UltrasoundRigidRegistrationOptions options;
    const auto result = RegisterUltrasoundRigid(data.CT, data.Ultrasound, data.Beam, data.Labels, start, options);
    std::cout << std::fixed << std::setprecision(3);
    std::cout << "-LC2 (lower is better): " << result.MetricInitial << " -> " << result.MetricFinal << " after "
              << result.Evaluations << " evaluations, " << result.Seconds << " s; stop: " << result.StopReason << "\n";
    std::cout << "mean TRE over the vertebrae: " << meanTRE(start) << " mm at the start, " << meanTRE(result.Transform)
              << " mm after registration\n";
    if (result.MetricFinal < result.MetricInitial)
    {
      std::cout << "LC2 improved\n";
    }

    // 4. The result maps ultrasound world points to the CT.
    WriteTransformAtomic(result.Transform, output);
    std::cout << "wrote " << output << "\n";
  }
  catch (const std::exception & e)
  {
    std::cerr << "Example04_RigidLC2Registration: " << e.what() << std::endl;
    return 1;
  }
  return 0;
}
