/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
// spinereg_gw_scan CASE_DIR: LC2 of the recomposed CT at the case's global
// (rigid) pose and at its true per-vertebra poses, on evaluation grids
// 1, 2 and 4 times coarser than the ultrasound (diagnosis: where the
// groupwise similarity's optimum lies on a phantom case).
#include "itkGroupwiseLC2Metric.h"
#include "itkSpineRegCaseTruth.h"
#include "itkSpineRegIO.h"
#include "itkSpineRegLabelUtilities.h"
#include "itkSpineRegRigidPose.h"

#include <nlohmann/json.hpp>

#include <fstream>
#include <iostream>

int
main(int argc, char * argv[])
{
  using namespace itk::spinereg;
  if (argc < 2)
  {
    std::cerr << "usage: spinereg_gw_scan CASE_DIR" << std::endl;
    return 2;
  }
  try
  {
    const std::string      dir = argv[1];
    auto                   ct = ReadImage<CTImageType>(dir + "/ct.nii.gz", "CT");
    auto                   labels = ReadImage<LabelImageType>(dir + "/labels.nii.gz", "labels");
    auto                   us = ReadImage<UltrasoundImageType>(dir + "/us.nii.gz", "ultrasound");
    const auto             truth = ReadCaseTruth(dir + "/truth.json");
    itk::Vector<double, 3> beam;
    std::ifstream          in(dir + "/us.json");
    nlohmann::json         j;
    in >> j;
    for (unsigned k = 0; k < 3; ++k)
    {
      beam[k] = j.at("beam_direction").at(k).get<double>();
    }
    auto mask = UltrasoundMaskImageType::New();
    mask->CopyInformation(us);
    mask->SetRegions(us->GetLargestPossibleRegion());
    mask->Allocate();
    for (size_t v = 0; v < us->GetBufferedRegion().GetNumberOfPixels(); ++v)
    {
      mask->GetBufferPointer()[v] = us->GetBufferPointer()[v] != 0.0f;
    }
    const auto infos = ComputeLabelInfo(labels);
    for (unsigned shrink : { 1u, 2u, 4u })
    {
      auto p = itk::VertebraRigidParameterization::New();
      p->InitializeFromPose(infos, truth.Global);
      auto m = itk::GroupwiseLC2Metric::New();
      m->SetFixedImage(us);
      m->SetFixedImageMask(mask);
      m->SetMovingImage(ct);
      m->SetLabelImage(labels);
      m->SetParameterization(p);
      m->SetBeamDirection(beam);
      m->SetEvaluationShrinkFactor(shrink);
      m->Initialize();
      const double                             atRigid = -m->GetValue();
      std::vector<int>                         ls;
      std::vector<RigidTransformType::Pointer> ts;
      for (const auto & kv : truth.Vertebrae)
      {
        ls.push_back(kv.first);
        ts.push_back(ToRigidTransform(kv.second, p->GetTransform(p->GetBlockOfLabel(kv.first))->GetCenter()));
      }
      p->SetBlocks(ls, ts);
      const double atTruth = -m->GetValue();
      std::cout << "shrink " << shrink << ": LC2 at the global pose " << atRigid << ", at the true per-vertebra poses "
                << atTruth << " (alpha " << m->GetLastResult().Alpha << ", beta " << m->GetLastResult().Beta << ", N "
                << m->GetLastResult().NumberOfVoxels << ")" << std::endl;
    }
  }
  catch (const std::exception & e)
  {
    std::cerr << "spinereg_gw_scan: " << e.what() << std::endl;
    return 1;
  }
  return 0;
}
