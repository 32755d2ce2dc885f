/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
// Where is the optimum of the volume-gradient metrics? A check at the true
// pose of a phantom case, for the systematic error of biplanar registration:
//
//   spinereg_vg_bias --data DIR [--data NOISEFREE_DIR ...] [--threads T] [--methods vgc,nvgc]
//
// For each case directory and X-ray source (the case's simulated X-rays, and
// our own Siddon DRR of the CT at the true pose, which the metric's model
// matches up to the bone window), prints
//  - the metric's profile along each of the 6 pose parameters about the truth
//    (the offset of its minimum from the truth, by a parabola through the
//    three lowest samples: degrees for rotations, mm for translations), and
//  - the error (mTRE over every vertebra's box corners, translation and
//    rotation errors) of a fine-stage registration started AT the truth.
// An unbiased metric on consistent data has its minimum at the truth within
// the sampling noise (~0.1 mm, ~0.1 degree).
#include "itkSpineRegCaseTruth.h"
#include "itkSpineRegDRR.h"
#include "itkSpineRegIO.h"
#include "itkSpineRegLabelUtilities.h"
#include "itkSpineRegRigidPose.h"
#include "itkSpineRegXRayRegistration.h"
#include "itkVolumeGradientImageToImageMetric.h"

#include <algorithm>
#include <cmath>
#include <iomanip>
#include <iostream>
#include <sstream>

using namespace itk::spinereg;

namespace
{
/** Offset of the minimum of f sampled at x (parabola through the lowest sample and its neighbours). */
double
ArgMin(const std::vector<double> & x, const std::vector<double> & f)
{
  size_t b = 0;
  for (size_t k = 1; k < f.size(); ++k)
    if (f[k] < f[b])
      b = k;
  if (b == 0 || b + 1 == f.size())
    return x[b];
  const double h = x[b + 1] - x[b];
  const double d = f[b - 1] - 2 * f[b] + f[b + 1];
  return d > 0 ? x[b] + 0.5 * h * (f[b - 1] - f[b + 1]) / d : x[b];
}
} // namespace

int
main(int argc, char * argv[])
{
  std::vector<std::string> dirs;
  std::string              methodsArg = "vgc,nvgc";
  unsigned                 threads = 2;
  std::string              viewsArg = "2,1", sourcesArg = "case,drr";
  XRayRegistrationOptions  o;
  bool                     useLabels = true;
  for (int i = 1; i < argc; ++i)
  {
    const std::string a = argv[i];
    if (a == "--data" && i + 1 < argc)
      dirs.push_back(argv[++i]);
    else if (a == "--threads" && i + 1 < argc)
      threads = std::stoi(argv[++i]);
    else if (a == "--methods" && i + 1 < argc)
      methodsArg = argv[++i];
    else if (a == "--views" && i + 1 < argc)
      viewsArg = argv[++i];
    else if (a == "--sources" && i + 1 < argc)
      sourcesArg = argv[++i];
    else if (a == "--dilation" && i + 1 < argc)
      o.MaskDilationRadius = std::stoi(argv[++i]);
    else if (a == "--fraction" && i + 1 < argc)
      o.SignificantVoxelFraction = std::stod(argv[++i]);
    else if (a == "--window-min" && i + 1 < argc)
      o.WindowMinimumHU = std::stod(argv[++i]);
    else if (a == "--no-labels")
      useLabels = false;
    else
    {
      std::cerr << "usage: spinereg_vg_bias --data DIR [--data DIR ...] [--threads T] [--methods vgc,nvgc] "
                   "[--views 2,1] [--sources case,drr] [--dilation R] [--fraction F] [--window-min HU] [--no-labels]"
                << std::endl;
      return 2;
    }
  }
  if (dirs.empty())
  {
    std::cerr << "spinereg_vg_bias: give --data DIR" << std::endl;
    return 2;
  }
  std::vector<std::string> methods;
  {
    std::stringstream ss(methodsArg);
    std::string       m;
    while (std::getline(ss, m, ','))
      methods.push_back(m);
  }
  try
  {
    for (const auto & dir : dirs)
    {
      auto ct = ReadImage<CTImageType>(dir + "/ct.nii.gz", "CT");
      auto labels = ReadImage<LabelImageType>(dir + "/labels.nii.gz", "labels");
      auto truth = ReadCaseTruthDirectory(dir).Global;
      std::vector<ProjectionImageType::ConstPointer> xrays, drrs;
      std::vector<itk::XRayViewGeometry>             views;
      DRROptions                                     dro;
      dro.NumberOfThreads = threads;
      for (const char * n : { "ap", "lat" })
      {
        xrays.emplace_back(ReadImage<ProjectionImageType>(dir + "/xray_" + n + ".mha", "X-ray").GetPointer());
        views.push_back(itk::XRayViewGeometry::ReadJSON(dir + "/view_" + n + ".json"));
        if (sourcesArg.find("drr") != std::string::npos)
          drrs.emplace_back(RenderDRR(ct, views.back(), truth, dro).GetPointer());
      }
      o.NumberOfThreads = threads;
      const bool    vgr = std::find(methods.begin(), methods.end(), "vgr") != methods.end();
      const auto    prepared = PrepareXRayCT(ct, useLabels ? labels.GetPointer() : nullptr, 0, o, false, vgr);
      const double  fineSigmaMM = ResolveXRayStageSchedule(prepared, o).SmoothingSigmaMM.back();
      PointListType corners;
      for (const auto & li : ComputeLabelInfo(labels))
        corners.insert(corners.end(), li.Corners.begin(), li.Corners.end());
      const auto centreWorld = InvertRigid(truth)->TransformPoint(prepared.CentroidCT);
      auto       truthC = ToRigidTransform(truth, centreWorld); // centre = the registration's centre
      std::cout << "\n## " << dir << " (labels " << (useLabels ? "on" : "off") << ", dilation " << o.MaskDilationRadius
                << ", fraction " << o.SignificantVoxelFraction << ", window min " << o.WindowMinimumHU << " HU, "
                << prepared.Volume->Voxels.size() << " voxels)\n\n"
                << "| X-rays | method | views | argmin rx ry rz (deg) | argmin tx ty tz (mm) | from truth: mTRE mm | "
                   "trans mm | rot deg |\n|---|---|---|---|---|---|---|---|"
                << std::endl;
      for (const std::string source : { "case", "drr" })
      {
        if (sourcesArg.find(source) == std::string::npos)
          continue;
        const auto & img = source == "case" ? xrays : drrs;
        for (const auto & mname : methods)
        {
          const auto method = XRayRegistrationMethodFromString(mname);
          for (unsigned nViews : { 2u, 1u })
          {
            if (viewsArg.find(std::to_string(nViews)) == std::string::npos)
              continue;
            std::vector<ProjectionImageType::ConstPointer> xr(img.begin(), img.begin() + nViews);
            std::vector<itk::XRayViewGeometry>             vw(views.begin(), views.begin() + nViews);
            // the fine stage's metric, as RegisterXRay builds it
            auto metric = itk::VolumeGradientImageToImageMetric::New();
            metric->SetGradientVolume(prepared.Volume);
            auto T = RigidTransformType::New();
            T->SetFixedParameters(truthC->GetFixedParameters());
            T->SetParameters(truthC->GetParameters());
            metric->SetTransform(T);
            metric->SetMode(itk::VolumeGradientImageToImageMetric::ModeFromString(mname));
            const double   pixel = vw[0].GetSpacing()[0];
            const unsigned shrink =
              method == XRayRegistrationMethodEnum::VGC ? 1u : static_cast<unsigned>(std::floor(o.FinePixelMM / pixel));
            metric->SetDetectorShrinkFactor(std::max(1u, shrink));
            metric->SetXRaySmoothingSigma(fineSigmaMM / (pixel * std::max(1u, shrink)));
            metric->SetNumberOfWorkUnits(threads);
            for (unsigned v = 0; v < nViews; ++v)
              metric->AddView(vw[v], xr[v]);
            metric->Initialize();
            const auto          p0 = T->GetParameters();
            std::vector<double> arg(6);
            for (unsigned k = 0; k < 6; ++k)
            {
              std::vector<double> xs, fs;
              for (int s = -20; s <= 20; ++s)
              {
                const double d = 0.1 * s; // degrees or mm
                auto         p = p0;
                p[k] += k < 3 ? d * M_PI / 180.0 : d;
                xs.push_back(d);
                fs.push_back(metric->EvaluateAt(p));
              }
              arg[k] = ArgMin(xs, fs);
            }
            XRayRegistrationOptions fine = o;
            fine.SmoothingSigmaMM = { fineSigmaMM };
            fine.InitialStep = { 0.5 };
            fine.MinimumStep = 0.02;
            auto         r = RegisterXRay(prepared, xr, vw, method, XRayOptimizerEnum::BestNeighbor, truthC, fine);
            const auto   e = ComputeRigidPoseError(r.Transform, truth, centreWorld);
            const double m = ComputeTargetRegistrationError(r.Transform, truth, corners);
            std::cout << std::fixed << std::setprecision(2) << "| " << source << " | " << mname << " | " << nViews
                      << " | " << arg[0] << " " << arg[1] << " " << arg[2] << " | " << arg[3] << " " << arg[4] << " "
                      << arg[5] << " | " << m << " | " << e.TranslationMM << " | " << e.RotationDegrees << " |"
                      << std::defaultfloat << std::endl;
          }
        }
      }
    }
  }
  catch (const itk::ExceptionObject & e)
  {
    std::cerr << "spinereg_vg_bias: " << e.GetDescription() << std::endl;
    return 1;
  }
  return 0;
}
