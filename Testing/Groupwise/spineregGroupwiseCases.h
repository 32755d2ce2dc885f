/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef spineregGroupwiseCases_h
#define spineregGroupwiseCases_h

// Phantom cases for the groupwise evaluation, made with the Phantom module's
// public API only: the CT (and labels) of the natural spine, and an ultrasound
// acquired from an anatomy whose vertebrae moved (truth.Vertebrae), here a
// curvature change between CT and ultrasound on top of any per-vertebra
// perturbation the options ask for.

#include "itkSpinePhantomGenerator.h"
#include "itkSpineRegCaseTruth.h"
#include "itkSpineRegPhantomCase.h"
#include "itkSpineRegRigidPose.h"
#include "itkUltrasoundAcquisitionSimulator.h"

#include <nlohmann/json.hpp>

#include <cmath>
#include <map>
#include <sstream>
#include <string>
#include <vector>

namespace spinereg
{
/** Writes a phantom case (WritePhantomCase) whose ultrasound anatomy bends by
 * `changeDegrees` about the left-right axis at every joint (the pivot: the
 * midpoint of the two vertebral-body centres), the middle vertebra fixed, on
 * top of the case's own per-vertebra perturbations. truth.json is rewritten
 * with the new per-vertebra poses (its "info" gains "curvature_change_deg")
 * before the ultrasound is simulated from them. The X-rays stay those of the
 * unbent truth (the groupwise protocol does not use them). */
inline void
WriteCurvatureChangeCase(const std::string & dir, const itk::spinereg::PhantomCaseOptions & o, double changeDegrees)
{
  using namespace itk::spinereg;
  WritePhantomCase(dir, o);
  CaseTruth truth = ReadCaseTruthDirectory(dir);
  auto      gen = itk::SpinePhantomGenerator::New();
  gen->SetPreset(o.Preset == "small" ? itk::SpinePhantomGenerator::SizePreset::Small
                                     : itk::SpinePhantomGenerator::SizePreset::Full);
  gen->SetLevels(o.Levels);
  gen->SetCurvatureDegrees(o.CurvatureDegrees);
  const auto                               centres = gen->GetVertebraCenters();
  const std::vector<int>                   labels = gen->GetVertebraLabels(); // superior first
  const double                             a = changeDegrees * M_PI / 180.0;
  std::vector<RigidTransformType::Pointer> motion(labels.size()); // CT-space motion of each vertebra
  motion[0] = RigidTransformType::New();
  for (size_t k = 1; k < labels.size(); ++k)
  {
    RigidTransformType::InputPointType pivot;
    for (unsigned d = 0; d < 3; ++d)
    {
      pivot[d] = 0.5 * (centres.at(labels[k - 1])[d] + centres.at(labels[k])[d]);
    }
    // Bend at the joint, then move with the vertebra above.
    motion[k] = ComposeRigid(motion[k - 1], MakeRigidTransform(pivot, a, 0, 0, 0, 0, 0));
  }
  const auto     middle = InvertRigid(motion[labels.size() / 2]);
  nlohmann::json info = nlohmann::json::parse(truth.InfoJSON);
  for (size_t k = 0; k < labels.size(); ++k)
  {
    // The vertebra's bone at world p is the CT shape at truth(p): undo the bend.
    auto m = ComposeRigid(middle, motion[k]);
    truth.Vertebrae[labels[k]] = ComposeRigid(InvertRigid(m), truth.Vertebrae.at(labels[k]));
  }
  info["curvature_change_deg"] = changeDegrees;
  info["curvature_change_note"] =
    "ultrasound anatomy bent about the left-right axis at every joint (middle vertebra fixed); X-rays not updated";
  truth.InfoJSON = info.dump();
  WriteCaseTruth(dir + "/truth.json", truth);
  UltrasoundCaseOptions us;
  us.NumberOfWorkUnits = o.NumberOfWorkUnits;
  WriteUltrasoundCase(dir, o, us);
}
} // namespace spinereg

#endif
