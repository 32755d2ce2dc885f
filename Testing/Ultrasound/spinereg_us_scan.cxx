/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
// Diagnosis of the rigid LC2 landscape on a phantom case: -LC2 along each of
// the 6 Euler parameters through the true pose (1-D scans), on the evaluation
// grid of a given shrink factor, with or without the field-of-view mask.
// Optionally also the value at the pose of a transform file (an end point).
//
// Usage: spinereg_us_scan --data DIR [--shrink S] [--no-mask] [--range-mm X]
//                         [--range-deg Y] [--steps N] [--at T.tfm]
// Prints, per parameter, the offsets and -LC2 values and the offset of the
// minimum; a minimum away from 0 is a bias of the metric (or the phantom).
#include "itkLC2Metric.h"
#include "itkSpineRegEvaluationCase.h"
#include "itkSpineRegIO.h"
#include "itkSpineRegLabelUtilities.h"
#include "itkSpineRegRigidPose.h"
#include "itkSpineRegUltrasoundRegistration.h"
#include "itkSmoothingRecursiveGaussianImageFilter.h"

#include <chrono>
#include <cmath>
#include <cstring>
#include <iomanip>
#include <iostream>

int
main(int argc, char * argv[])
{
  using namespace itk::spinereg;
  std::string dir, at;
  unsigned    shrink = 1;
  bool        useMask = true;
  double      rangeMM = 10.0, rangeDeg = 10.0;
  int         steps = 10;
  double      smoothMM = 0.0;
  bool        fitBone = false;
  int         patchRadius = 0; // > 0: intensity-gradient patch LC2 with this radius
  for (int i = 1; i < argc; ++i)
  {
    const std::string a = argv[i];
    auto              next = [&]() -> std::string {
      if (i + 1 >= argc)
      {
        std::cerr << "missing value after " << a << std::endl;
        std::exit(2);
      }
      return argv[++i];
    };
    if (a == "--data")
      dir = next();
    else if (a == "--shrink")
      shrink = static_cast<unsigned>(std::stoi(next()));
    else if (a == "--no-mask")
      useMask = false;
    else if (a == "--range-mm")
      rangeMM = std::stod(next());
    else if (a == "--range-deg")
      rangeDeg = std::stod(next());
    else if (a == "--steps")
      steps = std::stoi(next());
    else if (a == "--smooth")
      smoothMM = std::stod(next());
    else if (a == "--fit-bone")
      fitBone = true;
    else if (a == "--patches")
      patchRadius = std::stoi(next());
    else if (a == "--at")
      at = next();
    else
    {
      std::cerr << "usage: spinereg_us_scan --data DIR [--shrink S] [--no-mask] [--range-mm X] [--range-deg Y] "
                   "[--steps N] [--smooth SIGMA_MM] [--fit-bone] [--patches R] [--at T.tfm]"
                << std::endl;
      return 2;
    }
  }
  if (dir.empty() || steps < 1)
  {
    std::cerr << "spinereg_us_scan: --data DIR is required" << std::endl;
    return 2;
  }
  try
  {
    const auto   evalCase = LoadEvaluationCase(dir);
    auto         us = ReadImage<UltrasoundImageType>(dir + "/us.nii.gz", "ultrasound");
    const auto   beam = ReadCaseBeamDirection(dir);
    const auto & ct = evalCase.CT;
    const auto & truth = evalCase.Truth;
    // The rotation centre RegisterUltrasoundRigid uses: the labelled spine's centroid in the world.
    const auto &          infos = evalCase.Info;
    double                w = 0.0;
    itk::Point<double, 3> c;
    c.Fill(0.0);
    for (const auto & info : infos)
    {
      for (unsigned d = 0; d < 3; ++d)
      {
        c[d] += info.Centroid[d] * info.NumberOfVoxels;
      }
      w += info.NumberOfVoxels;
    }
    for (unsigned d = 0; d < 3; ++d)
    {
      c[d] /= w;
    }
    const auto centre = InvertRigid(truth.Global)->TransformPoint(c);
    auto       transform = ToRigidTransform(truth.Global, centre);
    const auto p0 = transform->GetParameters();

    auto metric = itk::LC2Metric::New();
    metric->SetFixedImage(us);
    CTImageType::ConstPointer moving = ct;
    if (smoothMM > 0.0)
    {
      // As RegisterUltrasoundRigid's coarse levels: a Gaussian-smoothed crop of the CT.
      auto crop = CropCTToUltrasound(ct, us, MakeUltrasoundFieldOfViewMask(us), transform, 40.0);
      auto smooth = itk::SmoothingRecursiveGaussianImageFilter<CTImageType, CTImageType>::New();
      smooth->SetInput(crop);
      smooth->SetSigma(smoothMM);
      smooth->Update();
      moving = smooth->GetOutput();
    }
    metric->SetMovingImage(moving);
    metric->SetMovingTransform(transform);
    metric->SetBeamDirection(beam);
    metric->SetEvaluationShrinkFactor(shrink);
    metric->SetMinimumOverlapFraction(0.5);
    metric->SetFitBoneInterfaceValue(fitBone);
    if (patchRadius > 0)
    {
      metric->SetUseIntensityGradientPatchLC2(true);
      metric->SetPatchRadius(static_cast<unsigned>(patchRadius));
    }
    UltrasoundMaskImageType::Pointer mask;
    if (useMask)
    {
      mask = MakeUltrasoundFieldOfViewMask(us);
      metric->SetFixedImageMask(mask);
    }
    metric->Initialize();
    std::cout << std::fixed << std::setprecision(5);
    std::cout << "case " << dir << ", shrink " << shrink << ", mask " << (useMask ? "non-zero voxels" : "none")
              << ", beam " << beam << std::endl;
    const double truthValue = metric->GetValue();
    const auto & r = metric->GetLastResult();
    std::cout << "-LC2 at the truth: " << truthValue << " (alpha " << r.Alpha << ", beta " << r.Beta << ", gamma "
              << r.Gamma << ", psi " << r.Psi << ", N " << r.NumberOfVoxels << ")" << std::endl;
    if (!at.empty())
    {
      auto end = ToRigidTransform(ReadRigidTransform(at), centre);
      transform->SetParameters(end->GetParameters());
      std::vector<int> none;
      PointListType    corners;
      for (const auto & info : infos)
      {
        for (const auto & p : info.Corners)
        {
          corners.push_back(InvertRigid(truth.Global)->TransformPoint(p));
        }
      }
      std::cout << "-LC2 at " << at << ": " << metric->GetValue() << " (TRE over all corners "
                << ComputeTargetRegistrationError(end, truth.Global, corners) << " mm)" << std::endl;
      transform->SetParameters(p0);
    }
    {
      const auto t0 = std::chrono::steady_clock::now();
      const int  repeats = 20;
      for (int r = 0; r < repeats; ++r)
      {
        metric->GetValue();
      }
      std::cout << "time per evaluation: "
                << 1e3 * std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() / repeats << " ms"
                << std::endl;
    }
    const char * names[6] = { "rx (deg)", "ry (deg)", "rz (deg)", "tx (mm)", "ty (mm)", "tz (mm)" };
    for (unsigned k = 0; k < 6; ++k)
    {
      const double range = k < 3 ? rangeDeg : rangeMM;
      const double unit = k < 3 ? M_PI / 180.0 : 1.0;
      double       best = 1e300, bestAt = 0.0;
      std::cout << names[k] << ":";
      for (int s = -steps; s <= steps; ++s)
      {
        const double off = range * s / steps;
        auto         p = p0;
        p[k] += off * unit;
        transform->SetParameters(p);
        const double v = metric->GetValue();
        if (v < best)
        {
          best = v;
          bestAt = off;
        }
        std::cout << " " << std::setprecision(2) << off << ":" << std::setprecision(4) << v;
      }
      std::cout << std::endl
                << "  minimum at " << std::setprecision(2) << bestAt << " (" << std::setprecision(5) << best << ")"
                << std::endl;
    }
  }
  catch (const std::exception & e)
  {
    std::cerr << "spinereg_us_scan: " << e.what() << std::endl;
    return 1;
  }
  return 0;
}
