/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
// Example 05: groupwise CT-to-ultrasound registration with the spine model.
//
// Between the preoperative CT and surgery the patient lies differently, and
// the spine bends: each vertebra moves a little on its own. Groupwise
// registration (Gill 2009) gives every vertebra its own rigid transform
// (6 parameters each), composes the transformed vertebrae (with the tissue
// attached to them) into one volume and scores it against the ultrasound
// with patch-wise LC2 of its intensity and gradients. Free vertebrae could
// drift into nonsense; a biomechanical model keeps them plausible: springs
// between neighbours (a 6x6 stiffness per joint) whose energy E is
// subtracted, weighted by sigma: BCLC2 = LC2 - sigma E. CMA-ES searches the
// 6 n parameters, starting from a rigid LC2 registration (example 04).
//
// Usage: Example05_GroupwiseUltrasound [caseDir] [outDir]
#include "SpineRegExampleCase.h"
#include "itkSpineRegGroupwiseRegistration.h"

#include <iomanip>
#include <iostream>

using namespace spinereg_example;

int
main(int argc, char * argv[])
{
  const std::string caseDir = argc > 1 ? argv[1] : "case";
  const std::string outDir = argc > 2 ? argv[2] : "groupwise";
  try
  {
    // 1. The data: a small phantom whose spine bent by 15 degrees about its
    //    joints between the CT and the ultrasound (CurveChangeDegrees, as
    //    `spinereg phantom --curve-change 15`): the truth holds one pose per
    //    vertebra. Three levels keep the example quick.
    PhantomCaseOptions phantom = SmallPhantom(5);
    phantom.Levels = "L2-L4";
    phantom.CurveChangeDegrees = 15.0;
    const UltrasoundCase data = ReadUltrasoundCase(caseDir, phantom);
    const CaseTruth &    truth = data.Truth;
    const auto           info = ComputeLabelInfo(data.Labels);

    // The error of one vertebra: TRE over its box corners against its own truth.
    auto vertebraTRE = [&](const LabelInfo & i, const RigidTransformType * estimate) {
      return VertebraTRE(i, TruePose(truth, i.Label), estimate);
    };

    // 2. The start: the spine's global pose, displaced by 3 mm / 2 degrees.
    const auto   centreWorld = SpineCentreInWorld(info, truth.Global);
    const double deg = itk::Math::pi / 180.0;
    auto         start =
      ComposeRigid(truth.Global, MakeRigidTransform(centreWorld, 2 * deg, -2 * deg, 1 * deg, 3.0, -2.0, 2.0));

    // 3. Register: the rigid LC2 step, then CMA-ES, first on each vertebra's
    //    6 parameters alone on LC2, then over all 3 x 6 block parameters on
    //    BCLC2 with the default sigma, a budget kept small for the example
    //    (the evaluation protocol uses the defaults).
    UltrasoundGroupwiseRegistrationOptions options;
    options.EvaluationsPerLevel = { 150, 150 };
    const auto result = RegisterUltrasoundGroupwise(data.CT, data.Ultrasound, data.Beam, data.Labels, start, options);
    std::cout << std::fixed << std::setprecision(3);
    std::cout << "rigid step: " << result.RigidSeconds << " s; groupwise: " << result.Evaluations << " evaluations in "
              << result.GroupwiseSeconds << " s; stop: " << result.StopReason << "\n";
    std::cout << "-BCLC2 (lower is better): " << result.MetricInitial << " -> " << result.MetricFinal << "  (LC2 "
              << result.LC2Initial << " -> " << result.LC2Final << ", spring energy " << result.EnergyInitial << " -> "
              << result.EnergyFinal << ")\n";

    // 4. Per-vertebra errors: start, after the rigid step, after groupwise.
    std::cout << "vertebra  TRE start  after rigid  after groupwise (mm)\n";
    for (const auto & i : info)
    {
      const int block = result.Vertebrae->GetBlockOfLabel(i.Label);
      std::cout << "  " << std::left << std::setw(8) << VertebraName(i.Label) << std::right << std::setw(9)
                << vertebraTRE(i, start) << std::setw(13) << vertebraTRE(i, result.Rigid) << std::setw(17)
                << (block >= 0 ? vertebraTRE(i, result.Vertebrae->GetTransform(block)) : -1.0) << "\n";
    }
    // Reported, not assumed: on the phantom the ultrasound methods are still
    // being improved, and the groupwise search can end worse than it started.
    std::cout << (result.MetricFinal < result.MetricInitial ? "BCLC2 improved\n"
                                                            : "BCLC2 did not improve on its start\n");

    // 5. The result: rigid.tfm and one vertebra_<label>.tfm per vertebra (the
    //    `spinereg register-us --mode groupwise` layout).
    MakeDirectories(outDir);
    WriteTransformAtomic(result.Rigid, outDir + "/rigid.tfm");
    for (unsigned b = 0; b < result.Vertebrae->GetNumberOfBlocks(); ++b)
    {
      WriteTransformAtomic(result.Vertebrae->GetTransform(b),
                           outDir + "/vertebra_" + std::to_string(result.Vertebrae->GetLabel(b)) + ".tfm");
    }
    std::cout << "groupwise: " << result.Vertebrae->GetNumberOfBlocks() << " vertebra transforms written to " << outDir
              << "\n";
  }
  catch (const std::exception & e)
  {
    std::cerr << "Example05_GroupwiseUltrasound: " << e.what() << std::endl;
    return 1;
  }
  return 0;
}
