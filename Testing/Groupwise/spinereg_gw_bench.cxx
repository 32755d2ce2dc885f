/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
// spinereg_gw_bench CASE_DIR [--evaluations N] [--threads T] [--seed S]: the
// cost of one groupwise evaluation as the registration's defaults make it
// (intensity-gradient beam patches of 5 mm half-width with a 2 mm bone echo,
// on a grid of about 1.2 mm, the soft tissue fixed at the case's global pose
// with a 3 mm shell per vertebra, the outside air as coupling gel), at N
// poses of the middle vertebra drawn within +-4 mm / +-4 deg of the global
// pose, the others held: each pose evaluated whole (every block composed,
// every patch) and with the middle vertebra as GroupwiseLC2Metric's
// VaryingBlock (it alone composed onto the others, only the patch rows its
// box reaches). Prints ms per evaluation of both and their ratio, and fails
// (exit 1) when any value differs by a bit; exit 77 when CASE_DIR has no
// case. The case is read as `spinereg evaluate groupwise` reads it; only its
// global pose is used.
#include "itkGroupwiseLC2Metric.h"
#include "itkSpineRegCaseTruth.h"
#include "itkSpineRegEvaluationCase.h"
#include "itkSpineRegGroupwiseRegistration.h"
#include "itkSpineRegIO.h"
#include "itkSpineRegLabelUtilities.h"
#include "itkSpineRegRigidPose.h"
#include "itkSpineRegUltrasoundRegistration.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <fstream>
#include <iostream>
#include <random>
#include <string>

int
main(int argc, char * argv[])
{
  using namespace itk::spinereg;
  if (argc < 2)
  {
    std::cerr << "usage: spinereg_gw_bench CASE_DIR [--evaluations N] [--threads T] [--seed S]" << std::endl;
    return 2;
  }
  try
  {
    const std::string dir = argv[1];
    unsigned          evaluations = 40, threads = 2, seed = 1;
    for (int i = 2; i < argc; ++i)
    {
      const std::string k = argv[i];
      if (i + 1 >= argc)
      {
        throw std::runtime_error(k + " needs a value");
      }
      const long v = std::stol(argv[++i]);
      if (v < 1)
      {
        throw std::runtime_error(k + " must be at least 1");
      }
      if (k == "--evaluations")
        evaluations = static_cast<unsigned>(v);
      else if (k == "--threads")
        threads = static_cast<unsigned>(v);
      else if (k == "--seed")
        seed = static_cast<unsigned>(v);
      else
        throw std::runtime_error("unknown option " + k);
    }
    if (!std::ifstream(dir + "/ct.nii.gz"))
    {
      std::cout << "spinereg_gw_bench: no case at " << dir << " (skipped)" << std::endl;
      return 77;
    }
    const UltrasoundGroupwiseRegistrationOptions defaults;
    auto                                         ct = ReplaceOutsideAirWithCouplingGel(
      ReadImage<CTImageType>(dir + "/ct.nii.gz", "CT"), defaults.AirThresholdHU, defaults.CouplingGelHU);
    auto labels = ReadImage<LabelImageType>(dir + "/labels.nii.gz", "labels");
    auto us = ReadImage<UltrasoundImageType>(dir + "/us.nii.gz", "ultrasound");
    auto truth = ReadCaseTruthDirectory(dir);
    // Only the vertebrae the ultrasound covers are blocks.
    KeepScoredLevelsLabelled(labels, truth);
    const auto global = ToRigidTransform(truth.Global, truth.Global->GetCenter());
    auto       p = itk::VertebraRigidParameterization::New();
    p->InitializeFromPose(ComputeLabelInfo(labels), global);
    const auto shrink = ShrinkFactorsForSpacing(defaults.LevelSpacingMM, us).back();
    const auto spacing = shrink * std::min({ us->GetSpacing()[0], us->GetSpacing()[1], us->GetSpacing()[2] });
    auto       m = itk::GroupwiseLC2Metric::New();
    m->SetFixedImage(us);
    m->SetFixedImageMask(MakeUltrasoundFieldOfViewMask(us));
    m->SetMovingImage(ct);
    m->SetLabelImage(labels);
    m->SetParameterization(p);
    m->SetBeamDirection(ReadCaseBeamDirection(dir));
    m->SetEvaluationShrinkFactor(shrink);
    m->SetBackgroundTransform(global);
    m->SetTissueShellMM(defaults.TissueShellMM);
    SetUltrasoundMeasure(
      m.GetPointer(), defaults.MeasurePerLevel.back(), defaults.PatchHalfWidthMM.back(), spacing, defaults.EchoDepthMM);
    m->SetMaximumNumberOfThreads(threads);
    m->Initialize();

    const unsigned                                                  middle = p->GetNumberOfBlocks() / 2;
    const auto                                                      start = p->GetParameters();
    std::mt19937                                                    rng(seed);
    std::uniform_real_distribution<double>                          unit(-1.0, 1.0);
    std::vector<itk::VertebraRigidParameterization::ParametersType> poses;
    for (unsigned k = 0; k < evaluations; ++k)
    {
      auto x = start;
      for (unsigned q = 0; q < 6; ++q)
      {
        x[6 * middle + q] += q < 3 ? 4.0 * M_PI / 180.0 * unit(rng) : 4.0 * unit(rng);
      }
      poses.push_back(x);
    }
    // Each way once to warm up, then timed over the same poses.
    auto run = [&](int varying, std::vector<double> & values) {
      m->SetVaryingBlock(varying);
      p->SetParameters(poses[0]);
      (void)m->GetValue();
      values.clear();
      const auto t0 = std::chrono::steady_clock::now();
      for (const auto & x : poses)
      {
        p->SetParameters(x);
        values.push_back(m->GetValue());
      }
      return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count() / poses.size();
    };
    std::vector<double> whole, varying;
    const double        wholeMs = run(-1, whole);
    const double        varyingMs = run(static_cast<int>(middle), varying);
    unsigned            differ = 0;
    for (size_t k = 0; k < whole.size(); ++k)
    {
      differ += whole[k] != varying[k] ? 1u : 0u;
    }
    const auto infos = ComputeLabelInfo(labels);
    std::cout << "groupwise evaluation, " << p->GetNumberOfBlocks() << " blocks, "
              << VertebraName(p->GetLabel(middle), infos) << " varying, grid shrink " << shrink << ", " << threads
              << " threads, " << evaluations << " poses: whole " << wholeMs << " ms, varying block " << varyingMs
              << " ms, ratio " << wholeMs / varyingMs << "; values differing: " << differ << std::endl;
    return differ == 0 ? 0 : 1;
  }
  catch (const std::exception & e)
  {
    std::cerr << "spinereg_gw_bench: " << e.what() << std::endl;
    return 1;
  }
}
