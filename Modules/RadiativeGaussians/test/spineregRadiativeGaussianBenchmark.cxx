/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
// Benchmark and random-start evaluation of the radiative-Gaussian route.
//
//   spineregRadiativeGaussianBenchmark [--trials N] [--seed S] [--range-mm X] [--range-deg Y]
//                                      [--data DIR --level L] [--prior FILE.radgs] [--throughput 0|1]
//
// Prints the rasterizer throughput (Gaussian-pixel pairs per second, render
// and gradient), the voxelizer throughput (Gaussian-voxel pairs per second),
// then runs RegisterGaussian from N random starts (uniform +-X mm, +-Y deg per
// parameter around the truth) and prints success rate (mTRE < 2 mm), mTRE
// over the vertebra's voxels (mean, std, median), the reconstruction SSIM and
// PSNR of the voxelized reconstruction against the truth vertebra, and the
// time per vertebra. Without --data it uses the in-code test vertebra with
// ray-cast X-rays; with --data it reads a phantom case directory (ct.nii.gz,
// labels.nii.gz, xray_ap.mha, xray_lat.mha, view_ap.json, view_lat.json,
// truth.json). --prior reads the prior from FILE when it exists and otherwise
// fits it and writes it there (the prior is a property of the CT vertebra:
// fitted once, reused across runs); --throughput 0 skips the throughput part.
// Option overrides for experiments: --pose-iterations N, --refine-iterations N,
// --pose-coarse-factor F, --pose-blur MM, --registration-iterations N,
// --sampling P, --coarse-shrink F (0 = one level), --lattice MM (prior fit), --only K (run trial K alone),
// --pose-start-deg D (0 = one start), --pose-start-iterations N.

#include "itkRadiativeGaussianProjector.h"
#include "itkRadiativeGaussianRegistration.h"
#include "itkRadiativeGaussianSource.h"
#include "itkRadiativeGaussianTestVertebra.h"
#include "itkSpineRegCaseTruth.h"
#include "itkSpineRegIO.h"
#include "itkSpineRegLabelUtilities.h"
#include "itkSpineRegRigidPose.h"
#include "itkResampleImageFilter.h"
#include "itkLinearInterpolateImageFunction.h"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <ctime>
#include <cstring>
#include <fstream>
#include <iostream>
#include <numeric>
#include <random>
#include <string>

using namespace itk::spinereg;
using Clock = std::chrono::steady_clock;

namespace
{
double
Seconds(Clock::time_point a)
{
  return std::chrono::duration<double>(Clock::now() - a).count();
}

// Mean TRE over (every second) label voxel, in the world.
double
MeanTRE(const RigidTransformType * est, const RigidTransformType * truth, const LabelImageType * labels, int level)
{
  auto                                                   inv = truth->GetInverseTransform();
  double                                                 sum = 0;
  size_t                                                 n = 0;
  itk::ImageRegionConstIteratorWithIndex<LabelImageType> it(labels, labels->GetLargestPossibleRegion());
  for (; !it.IsAtEnd(); ++it)
  {
    const auto & idx = it.GetIndex();
    if (it.Get() != level || (idx[0] + idx[1] + idx[2]) % 2)
    {
      continue;
    }
    LabelImageType::PointType p;
    labels->TransformIndexToPhysicalPoint(idx, p);
    const auto w = inv->TransformPoint(p);
    sum += (est->TransformPoint(w) - p).GetNorm();
    ++n;
  }
  return n ? sum / n : 0.0;
}
} // namespace

int
main(int argc, char * argv[])
{
  int         trials = 10;
  unsigned    seed = 1;
  double      rangeMM = 10, rangeDeg = 10;
  std::string data;
  int         level = 22;
  std::string priorFile;
  bool        throughput = true;
  int         only = -1; // run only this trial (the others' starts are drawn and skipped)
  // Option overrides (negative = keep the default).
  double poseIters = -1, refineIters = -1, regIters = -1, sampling = -1, coarse = -1, shrink0 = -1, lattice = -1,
         blur = -1, startDeg = -1, startIters = -1;
  for (int a = 1; a + 1 < argc; a += 2)
  {
    const std::string k = argv[a];
    if (k == "--trials")
      trials = std::atoi(argv[a + 1]);
    else if (k == "--seed")
      seed = static_cast<unsigned>(std::atoi(argv[a + 1]));
    else if (k == "--range-mm")
      rangeMM = std::atof(argv[a + 1]);
    else if (k == "--range-deg")
      rangeDeg = std::atof(argv[a + 1]);
    else if (k == "--data")
      data = argv[a + 1];
    else if (k == "--level")
      level = std::atoi(argv[a + 1]);
    else if (k == "--prior")
      priorFile = argv[a + 1];
    else if (k == "--throughput")
      throughput = std::atoi(argv[a + 1]) != 0;
    else if (k == "--pose-iterations")
      poseIters = std::atof(argv[a + 1]);
    else if (k == "--refine-iterations")
      refineIters = std::atof(argv[a + 1]);
    else if (k == "--registration-iterations")
      regIters = std::atof(argv[a + 1]);
    else if (k == "--sampling")
      sampling = std::atof(argv[a + 1]);
    else if (k == "--pose-coarse-factor")
      coarse = std::atof(argv[a + 1]);
    else if (k == "--coarse-shrink")
      shrink0 = std::atof(argv[a + 1]);
    else if (k == "--pose-blur")
      blur = std::atof(argv[a + 1]);
    else if (k == "--pose-start-deg")
      startDeg = std::atof(argv[a + 1]);
    else if (k == "--pose-start-iterations")
      startIters = std::atof(argv[a + 1]);
    else if (k == "--only")
      only = std::atoi(argv[a + 1]);
    else if (k == "--lattice")
      lattice = std::atof(argv[a + 1]);
    else
    {
      std::cerr << "unknown option " << k << std::endl;
      return 2;
    }
  }
  try
  {
    CTImageType::Pointer                           ct;
    LabelImageType::Pointer                        labels;
    std::vector<itk::XRayViewGeometry>             views;
    std::vector<ProjectionImageType::ConstPointer> xrays;
    RigidTransformType::Pointer                    truth;
    if (data.empty())
    {
      auto tc = radgstest::MakeVertebraCT(1.0);
      ct = tc.CT;
      labels = tc.Labels;
      itk::spinereg::RigidTransformType::InputPointType c;
      c.Fill(0);
      truth = MakeRigidTransform(c, 0.06, -0.04, 0.09, 2.0, -3.0, 100.0);
      CTImageType::PointType cc;
      cc[0] = 0;
      cc[1] = 0;
      cc[2] = 100;
      const auto iso = truth->GetInverseTransform()->TransformPoint(cc);
      for (double g : { 0.0, 90.0 })
      {
        views.push_back(radgstest::TestView(g, iso));
        xrays.push_back(radgstest::RayCast(ct, views.back(), truth).GetPointer());
      }
      std::cout << "data: in-code test vertebra (label 22), ray-cast AP and lateral X-rays " << views[0].GetSize()[0]
                << "x" << views[0].GetSize()[1] << " at " << views[0].GetSpacing()[0] << " mm" << std::endl;
    }
    else
    {
      ct = ReadImage<CTImageType>(data + "/ct.nii.gz", "CT");
      labels = ReadImage<LabelImageType>(data + "/labels.nii.gz", "labels");
      for (const char * v : { "ap", "lat" })
      {
        views.push_back(itk::XRayViewGeometry::ReadJSON(data + "/view_" + v + ".json"));
        xrays.push_back(
          ReadImage<ProjectionImageType>(data + "/xray_" + std::string(v) + ".mha", "X-ray").GetPointer());
      }
      const auto t = ReadCaseTruth(data + "/truth.json");
      truth = t.Vertebrae.count(level) ? t.Vertebrae.at(level) : t.Global;
      std::cout << "data: " << data << " level " << level << std::endl;
    }

    // ---- Prior (preoperative).
    GaussianRegistrationOptions options;
    if (poseIters >= 0)
      options.Reconstruction.PoseIterations = static_cast<unsigned>(poseIters);
    if (refineIters >= 0)
      options.Reconstruction.RefineIterations = static_cast<unsigned>(refineIters);
    if (coarse >= 0)
      options.Reconstruction.PoseCoarseFactor = static_cast<unsigned>(coarse);
    if (regIters >= 0)
      options.Registration.Iterations = static_cast<unsigned>(regIters);
    if (sampling >= 0)
      options.Registration.SamplingPercentage = sampling;
    if (shrink0 == 0)
    {
      options.Registration.ShrinkFactors = { 1 };
      options.Registration.SmoothingSigmasMM = { 0.0 };
    }
    else if (shrink0 > 0)
      options.Registration.ShrinkFactors[0] = static_cast<unsigned>(shrink0);
    if (blur >= 0)
      options.Reconstruction.PoseBlurMM = blur;
    if (startDeg >= 0)
      options.Reconstruction.PoseStartRotationDegrees = startDeg;
    if (startIters >= 0)
      options.Reconstruction.PoseStartIterations = static_cast<unsigned>(startIters);
    if (lattice > 0)
      options.PriorFit.LatticeSpacing = lattice;
    auto                         t0 = Clock::now();
    RadiativeGaussianPriorResult prior;
    if (!priorFile.empty() && std::ifstream(priorFile).good())
    {
      prior.Gaussians = itk::RadiativeGaussianSet::Read(priorFile);
      prior.Target = ComputeVertebraAttenuation(
        ct, labels, level, options.PriorFit.MuWater, options.PriorFit.MarginMM, options.PriorFit.BackgroundHU);
      std::cout << "prior read from " << priorFile << ": N = " << prior.Gaussians.GetNumberOfGaussians() << std::endl;
    }
    else
    {
      prior = FitRadiativeGaussianPrior(ct, labels, level, options.PriorFit);
      std::cout << "prior fit: N = " << prior.Gaussians.GetNumberOfGaussians() << ", PSNR " << prior.PSNR
                << " dB, SSIM " << prior.SSIM << ", " << Seconds(t0) << " s" << std::endl;
      if (!priorFile.empty())
      {
        prior.Gaussians.Write(priorFile);
      }
    }
    options.Prior = prior.Gaussians;
    // The 3D/3D target, also preoperative: computed once, reused by every trial.
    options.Target = PrepareGaussianVertebra(ct, labels, level, options).Target.GetPointer();

    // ---- Rasterizer throughput.
    if (throughput)
    {
      auto projector = itk::RadiativeGaussianProjector::New();
      projector->SetGaussians(prior.Gaussians.Transformed(InvertRigid(truth)));
      projector->SetView(views[0]);
      auto      img = projector->Render();
      const int reps = 5;
      auto      t1 = Clock::now();
      for (int r = 0; r < reps; ++r)
      {
        img = projector->Render();
      }
      const double        tr = Seconds(t1) / reps;
      const double        pairsR = projector->GetNumberOfPairs();
      std::vector<double> g;
      t1 = Clock::now();
      for (int r = 0; r < reps; ++r)
      {
        projector->ComputeGradient(img, g, nullptr);
      }
      const double tg = Seconds(t1) / reps;
      std::cout << "rasterizer: " << views[0].GetSize()[0] << "x" << views[0].GetSize()[1] << " detector, "
                << prior.Gaussians.GetNumberOfGaussians() << " Gaussians: render " << tr * 1e3 << " ms ("
                << pairsR / tr / 1e6 << " M pairs/s), gradient " << tg * 1e3 << " ms ("
                << projector->GetNumberOfPairs() / tg / 1e6 << " M pairs/s), "
                << itk::MultiThreaderBase::GetGlobalDefaultNumberOfThreads() << " threads" << std::endl;
    }
    // ---- Voxelizer throughput.
    if (throughput)
    {
      auto src = itk::RadiativeGaussianSource::New();
      src->SetReferenceImage(prior.Target);
      src->SetGaussians(prior.Gaussians);
      src->Update();
      const int reps = 5;
      auto      t1 = Clock::now();
      for (int r = 0; r < reps; ++r)
      {
        src->Modified();
        src->Update();
      }
      const double tv = Seconds(t1) / reps;
      std::cout << "voxelizer: " << prior.Target->GetBufferedRegion().GetNumberOfPixels() << " voxels, " << tv * 1e3
                << " ms (" << src->GetNumberOfEvaluations() / tv / 1e6 << " M pairs/s)" << std::endl;
    }

    // ---- Random starts.
    auto truthVertebra =
      ComputeVertebraAttenuation(ct, labels, level, options.PriorFit.MuWater, 10.0, options.PriorFit.BackgroundHU);
    std::mt19937                     rng(seed);
    std::uniform_real_distribution<> u(-1, 1);
    std::vector<double>              tres, tre0, times, ssims, psnrs, cpus;
    int                              success = 0;
    for (int t = 0; t < trials; ++t)
    {
      auto p = truth->GetParameters();
      for (int k = 0; k < 3; ++k)
      {
        p[k] += u(rng) * rangeDeg * M_PI / 180;
      }
      for (int k = 3; k < 6; ++k)
      {
        p[k] += u(rng) * rangeMM;
      }
      auto init = RigidTransformType::New();
      init->SetFixedParameters(truth->GetFixedParameters());
      init->SetParameters(p);
      if (only >= 0 && t != only)
      {
        continue;
      }
      const std::clock_t c0 = std::clock();
      const auto         r = RegisterGaussian(ct, labels, level, xrays, views, init, options);
      const double       cpu = static_cast<double>(std::clock() - c0) / CLOCKS_PER_SEC;
      cpus.push_back(cpu);
      const double e0 = MeanTRE(init, truth, labels, level);
      const double e = MeanTRE(r.Transform, truth, labels, level);
      const double e1 = MeanTRE(r.ReconstructionTransform, truth, labels, level);
      if (e1 > 2.0)
      {
        // The stage-1 error in the world: E = truth^-1 o estimate, its rotation
        // vector (deg) and its displacement at the vertebra's centroid.
        const auto   info = GetLabelInfo(labels, level);
        const auto   inv = InvertRigid(truth);
        const auto   w = inv->TransformPoint(info.Centroid);
        const auto   dE = inv->TransformPoint(r.ReconstructionTransform->TransformPoint(w)) - w;
        const auto   R = inv->GetMatrix() * r.ReconstructionTransform->GetMatrix();
        const double angle = std::acos(std::max(-1.0, std::min(1.0, 0.5 * (R[0][0] + R[1][1] + R[2][2] - 1))));
        const double sn = std::max(1e-12, 2 * std::sin(angle));
        std::printf(
          "  stage-1 error: rotation %.2f deg about (%.2f %.2f %.2f), displacement at the centroid (%.2f %.2f "
          "%.2f) mm; AP source (%.0f %.0f %.0f), lateral source (%.0f %.0f %.0f)\n",
          angle * 180 / M_PI,
          (R[2][1] - R[1][2]) / sn,
          (R[0][2] - R[2][0]) / sn,
          (R[1][0] - R[0][1]) / sn,
          dE[0],
          dE[1],
          dE[2],
          views[0].GetSource()[0] - w[0],
          views[0].GetSource()[1] - w[1],
          views[0].GetSource()[2] - w[2],
          views[1].GetSource()[0] - w[0],
          views[1].GetSource()[1] - w[1],
          views[1].GetSource()[2] - w[2]);
      }
      // Reconstruction quality: the reconstruction mapped into the CT by the truth, on the truth vertebra's grid.
      using ResampleType = itk::ResampleImageFilter<DensityImageType, DensityImageType>;
      auto resample = ResampleType::New();
      resample->SetInput(r.Reconstruction);
      resample->SetReferenceImage(truthVertebra);
      resample->UseReferenceImageOn();
      resample->SetTransform(truth->GetInverseTransform());
      resample->SetDefaultPixelValue(0);
      resample->Update();
      const double ssim = ComputeImageSSIM(resample->GetOutput(), truthVertebra);
      const double psnr = ComputeImagePSNR(resample->GetOutput(), truthVertebra);
      tres.push_back(e);
      tre0.push_back(e0);
      times.push_back(r.Seconds);
      ssims.push_back(ssim);
      psnrs.push_back(psnr);
      success += e < 2.0;
      std::printf("trial %2d: mTRE %6.2f -> (stage 1 %6.2f, pose loss %.3f -> %.3f) -> %6.3f mm, recon SSIM %.3f PSNR "
                  "%.1f dB, %.3f s (recon %.3f + reg %.3f), CPU %.3f s "
                  "(recon %.3f + reg %.3f), evals %u, %s\n",
                  t,
                  e0,
                  e1,
                  r.PoseLossInitial,
                  r.PoseLossFinal,
                  e,
                  ssim,
                  psnr,
                  r.Seconds,
                  r.ReconstructionSeconds,
                  r.RegistrationSeconds,
                  cpu,
                  r.ReconstructionCPUSeconds,
                  r.RegistrationCPUSeconds,
                  r.Evaluations,
                  r.Converged ? "converged" : "not converged");
    }
    if (trials > 0)
    {
      auto mean = [](const std::vector<double> & v) { return std::accumulate(v.begin(), v.end(), 0.0) / v.size(); };
      auto sd = [&](const std::vector<double> & v) {
        const double m = mean(v);
        double       s = 0;
        for (double x : v)
          s += (x - m) * (x - m);
        return std::sqrt(s / v.size());
      };
      auto sorted = tres;
      std::sort(sorted.begin(), sorted.end());
      double capture = 0; // largest initial mTRE among successes
      for (size_t k = 0; k < tres.size(); ++k)
        if (tres[k] < 2.0)
          capture = std::max(capture, tre0[k]);
      std::printf(
        "\n| starts | success (mTRE<2mm) | mTRE mean +- sd (mm) | median | initial mTRE | capture (max "
        "initial mTRE of a success) | recon SSIM | recon PSNR | wall time/vertebra (s) | CPU s/vertebra (process) |\n");
      std::printf("|---|---|---|---|---|---|---|---|---|---|\n");
      std::printf("| +-%g mm/+-%g deg x %d | %.0f%% | %.3f +- %.3f | %.3f | %.2f | %.2f mm | %.3f | %.1f dB | %.3f +- "
                  "%.3f | %.3f |\n",
                  rangeMM,
                  rangeDeg,
                  trials,
                  100.0 * success / trials,
                  mean(tres),
                  sd(tres),
                  sorted[sorted.size() / 2],
                  mean(tre0),
                  capture,
                  mean(ssims),
                  mean(psnrs),
                  mean(times),
                  sd(times),
                  mean(cpus));
    }
  }
  catch (const itk::ExceptionObject & e)
  {
    std::cerr << "error: " << e.GetDescription() << std::endl;
    return 1;
  }
  return 0;
}
