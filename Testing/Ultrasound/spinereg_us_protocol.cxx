/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
// The random-start protocol of `spinereg evaluate us` (Gill 2009: uniform
// +-10 mm / +-10 deg about the spine's centre, TRE = RMS of the 8 bounding-box
// corners of every vertebra, success = all vertebrae < 3 mm), with the
// registration settings on the command line, and optionally elastix from the
// very same starts in the same run (CT moving, ultrasound fixed, the start as
// elastix's initial transform, EulerTransform + AdvancedMattesMutualInformation,
// multi-resolution), so that both columns come from one command.
//
// Usage: spinereg_us_protocol --data DIR [--trials N] [--seed S]
//          [--optimizer one-plus-one|cmaes] [--shrink 4,2] [--threads N]
//          [--elastix] [--elastix-only] [--work DIR] [--verbose]
// The starts, TREs and statistics are the Evaluation module's, those of
// `spinereg evaluate us --data DIR --seed S`.
#include "itkSpineRegEvaluationCase.h"
#include "itkSpineRegEvaluationStatistics.h"
#include "itkSpineRegIO.h"
#include "itkSpineRegRandomStarts.h"
#include "itkSpineRegRigidPose.h"
#include "itkSpineRegUltrasoundRegistration.h"

#include "itkCastImageFilter.h"
#include "itkImageFileWriter.h"

#include <algorithm>
#include <filesystem>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <sstream>

namespace
{
using namespace itk::spinereg;

struct Column
{
  std::string                      Name;
  std::vector<std::vector<double>> TRE; // per trial, per vertebra
  std::vector<double>              Seconds;
  std::vector<double>              Evaluations;
  std::vector<bool>                Success;
};

/** Reads "(Name v1 v2 ...)" from an elastix TransformParameters file. */
std::vector<double>
ReadElastixValues(const std::string & file, const std::string & name)
{
  std::ifstream in(file);
  std::string   line;
  while (std::getline(in, line))
  {
    if (line.rfind("(" + name + " ", 0) == 0)
    {
      std::istringstream  is(line.substr(name.size() + 2));
      std::vector<double> v;
      double              x;
      while (is >> x)
        v.push_back(x);
      return v;
    }
  }
  itkGenericExceptionMacro(<< "no (" << name << " ...) in " << file);
}

void
WriteElastixEuler(const std::string & file, const RigidTransformType * t, const UltrasoundImageType * us)
{
  const auto    p = t->GetParameters();
  const auto    c = t->GetCenter();
  const auto    size = us->GetLargestPossibleRegion().GetSize();
  const auto    sp = us->GetSpacing();
  const auto    o = us->GetOrigin();
  const auto    D = us->GetDirection();
  std::ofstream f(file);
  f << std::setprecision(17);
  f << "(Transform \"EulerTransform\")\n(NumberOfParameters 6)\n(TransformParameters";
  for (unsigned i = 0; i < 6; ++i)
    f << " " << p[i];
  f << ")\n(InitialTransformParametersFileName \"NoInitialTransform\")\n(HowToCombineTransforms \"Compose\")\n"
    << "(FixedImageDimension 3)\n(MovingImageDimension 3)\n(FixedInternalImagePixelType \"float\")\n"
    << "(MovingInternalImagePixelType \"float\")\n(Size " << size[0] << " " << size[1] << " " << size[2] << ")\n"
    << "(Index 0 0 0)\n(Spacing " << sp[0] << " " << sp[1] << " " << sp[2] << ")\n(Origin " << o[0] << " " << o[1]
    << " " << o[2] << ")\n(Direction";
  for (unsigned j = 0; j < 3; ++j)
    for (unsigned i = 0; i < 3; ++i)
      f << " " << D(i, j); // column-major, as elastix writes it
  f << ")\n(UseDirectionCosines \"true\")\n(CenterOfRotationPoint " << c[0] << " " << c[1] << " " << c[2]
    << ")\n(ComputeZYX \"false\")\n(ResampleInterpolator \"FinalBSplineInterpolatorFloat\")\n"
    << "(FinalBSplineInterpolationOrder 1)\n(Resampler \"DefaultResampler\")\n(DefaultPixelValue 0)\n"
    << "(ResultImageFormat \"nii.gz\")\n(ResultImagePixelType \"float\")\n";
}

void
WriteElastixParameters(const std::string & file)
{
  std::ofstream f(file);
  f << "// Rigid CT (moving) to ultrasound (fixed): Mattes mutual information, multi-resolution.\n"
       "(FixedInternalImagePixelType \"float\")\n(MovingInternalImagePixelType \"float\")\n"
       "(FixedImageDimension 3)\n(MovingImageDimension 3)\n(UseDirectionCosines \"true\")\n"
       "(Registration \"MultiResolutionRegistration\")\n(Interpolator \"LinearInterpolator\")\n"
       "(ResampleInterpolator \"FinalBSplineInterpolator\")\n(Resampler \"DefaultResampler\")\n"
       "(FixedImagePyramid \"FixedSmoothingImagePyramid\")\n(MovingImagePyramid \"MovingSmoothingImagePyramid\")\n"
       "(Optimizer \"AdaptiveStochasticGradientDescent\")\n(Transform \"EulerTransform\")\n"
       "(Metric \"AdvancedMattesMutualInformation\")\n(AutomaticScalesEstimation \"true\")\n"
       "(AutomaticTransformInitialization \"false\")\n(HowToCombineTransforms \"Compose\")\n"
       "(NumberOfHistogramBins 32)\n(ErodeMask \"false\")\n(NumberOfResolutions 3)\n"
       "(MaximumNumberOfIterations 300)\n(NumberOfSpatialSamples 4000)\n(NewSamplesEveryIteration \"true\")\n"
       "(ImageSampler \"RandomCoordinate\")\n(CheckNumberOfSamples \"true\")\n(BSplineInterpolationOrder 1)\n"
       "(FinalBSplineInterpolationOrder 1)\n(DefaultPixelValue 0)\n(WriteResultImage \"false\")\n"
       "(ResultImageFormat \"nii.gz\")\n(ShowExactMetricValue \"false\")\n(RandomSeed 1)\n";
}
} // namespace

int
main(int argc, char * argv[])
{
  // elastix's working directory (--work): by default in the system's temporary directory.
  std::string dir, work = (std::filesystem::temp_directory_path() / "spinereg_us_protocol").string(),
                   optimizer = "default";
  long     trials = 10, seed = 1;
  unsigned threads = 0;
  bool     shrinkCT = false, runElastix = false, runLC2 = true, verbose = false, maxBone = false;
  double   levelFactor = 0.0, smoothFactor = -1.0, radiusMM = 0.0, radiusRad = 0.0, boundMM = 0.0, boundRad = 0.0;
  std::vector<long>     only;
  int                   restarts = -1, runs = -1;
  std::vector<unsigned> population;
  std::vector<unsigned> evals;
  std::vector<unsigned> shrink;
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
    else if (a == "--trials")
      trials = std::stol(next());
    else if (a == "--seed")
      seed = std::stol(next());
    else if (a == "--optimizer")
      optimizer = next();
    else if (a == "--threads")
      threads = static_cast<unsigned>(std::stoul(next()));
    else if (a == "--work")
      work = next();
    else if (a == "--elastix")
      runElastix = true;
    else if (a == "--elastix-only")
    {
      runElastix = true;
      runLC2 = false;
    }
    else if (a == "--shrink-ct")
      shrinkCT = true;
    else if (a == "--max-bone")
      maxBone = true;
    else if (a == "--smooth-factor")
      smoothFactor = std::stod(next());
    else if (a == "--only")
    {
      std::stringstream ss(next());
      std::string       tok;
      while (std::getline(ss, tok, ','))
        only.push_back(std::stol(tok));
    }
    else if (a == "--radius")
    {
      radiusMM = std::stod(next());
      radiusRad = std::stod(next());
    }
    else if (a == "--bounds")
    {
      boundMM = std::stod(next());
      boundRad = std::stod(next());
    }
    else if (a == "--level-factor")
      levelFactor = std::stod(next());
    else if (a == "--runs")
      runs = std::stoi(next());
    else if (a == "--restarts")
      restarts = std::stoi(next());
    else if (a == "--population")
    {
      std::stringstream ss(next());
      std::string       tok;
      while (std::getline(ss, tok, ','))
        population.push_back(static_cast<unsigned>(std::stoul(tok)));
    }
    else if (a == "--evals")
    {
      std::stringstream ss(next());
      std::string       tok;
      while (std::getline(ss, tok, ','))
        evals.push_back(static_cast<unsigned>(std::stoul(tok)));
    }
    else if (a == "--verbose")
      verbose = true;
    else if (a == "--shrink")
    {
      std::stringstream ss(next());
      std::string       tok;
      while (std::getline(ss, tok, ','))
        shrink.push_back(static_cast<unsigned>(std::stoul(tok)));
    }
    else
    {
      std::cerr << "usage: spinereg_us_protocol --data DIR [--trials N] [--seed S] [--optimizer one-plus-one|cmaes] "
                   "[--shrink 4,2] [--threads N] [--elastix] [--elastix-only] [--work DIR] [--verbose]"
                << std::endl;
      return 2;
    }
  }
  if (dir.empty() || trials < 1)
  {
    std::cerr << "spinereg_us_protocol: --data DIR is required" << std::endl;
    return 2;
  }
  try
  {
    const auto c = LoadEvaluationCase(dir);
    auto       us = ReadImage<UltrasoundImageType>(dir + "/us.nii.gz", "ultrasound");
    const auto beam = ReadCaseBeamDirection(dir);
    // As `spinereg evaluate us`: the vertebrae the case's ultrasound covers
    // (its truth's us_levels) when it says so, every labelled one otherwise;
    // the offsets about their centre, seen through the truth.
    const std::vector<int> & levels = c.Truth.ScoredLabels;
    std::vector<LabelInfo>   infos;
    for (const auto & info : c.Info)
      if (levels.empty() || std::find(levels.begin(), levels.end(), info.Label) != levels.end())
        infos.push_back(info);
    const auto           centreWorld = InvertRigid(c.Truth.Global)->TransformPoint(RegionCentre(c, levels));
    RandomStartGenerator starts(static_cast<unsigned>(seed), 10.0, 10.0);
    auto                 tres = [&](const RigidTransformType * estimate) { return VertebraTREs(c, estimate, levels); };

    UltrasoundRigidRegistrationOptions options;
    options.MaximumNumberOfThreads = threads;
    if (!shrink.empty())
      options.ShrinkFactors = shrink;
    if (radiusMM > 0.0)
    {
      options.InitialTranslationRadius = radiusMM;
      options.InitialRotationRadius = radiusRad;
    }
    if (boundMM > 0.0)
    {
      options.SearchRangeMM = boundMM;
      options.SearchRangeRadians = boundRad;
    }
    if (levelFactor > 0.0)
      options.LevelRadiusFactor = levelFactor;
    if (runs >= 1)
      options.FirstLevelRuns = static_cast<unsigned>(runs);
    if (restarts >= 0)
      options.NumberOfRestarts = static_cast<unsigned>(restarts);
    if (!population.empty())
      options.PopulationPerLevel = population;
    if (!evals.empty())
      options.EvaluationsPerLevel = evals;
    if (shrinkCT)
      options.ShrinkCTForCoarseLevels = true;
    if (maxBone)
      options.FitBoneInterfaceValue = false;
    if (smoothFactor >= 0.0)
      options.CoarseSmoothingFactor = smoothFactor;
    if (optimizer == "cmaes")
      options.Optimizer = UltrasoundRigidRegistrationOptions::OptimizerType::CMAES;
    else if (optimizer == "one-plus-one")
      options.Optimizer = UltrasoundRigidRegistrationOptions::OptimizerType::OnePlusOne;
    else if (optimizer != "default")
    {
      std::cerr << "unknown optimizer " << optimizer << std::endl;
      return 2;
    }

    // elastix inputs, written once: the CT (moving), the ultrasound (fixed) and its field-of-view mask.
    std::string ctFile, usFile, maskFile, paramFile;
    if (runElastix)
    {
      MakeDirectories(work);
      ctFile = work + "/ct.nii.gz";
      usFile = work + "/us.nii.gz";
      maskFile = work + "/us_mask.nii.gz";
      paramFile = work + "/rigid_mi.txt";
      // elastix reads the CT fastest uncompressed; the ultrasound keeps its grid (direction included).
      ctFile = work + "/ct.nii";
      WriteImageAtomic(c.CT.GetPointer(), ctFile);
      WriteImageAtomic(us.GetPointer(), usFile);
      WriteImageAtomic(MakeUltrasoundFieldOfViewMask(us).GetPointer(), maskFile);
      WriteElastixParameters(paramFile);
    }

    std::vector<double> initialTRE;
    Column              lc2, elx;
    lc2.Name = "LC2 (" +
               std::string(options.Optimizer == UltrasoundRigidRegistrationOptions::OptimizerType::CMAES ? "CMA-ES"
                                                                                                         : "(1+1)-ES") +
               ")";
    elx.Name = "elastix (Mattes MI)";
    for (long t = 0; t < trials; ++t)
    {
      auto start = starts.NextStart(c.Truth.Global, centreWorld);
      if (!only.empty() && std::find(only.begin(), only.end(), t) == only.end())
        continue;
      initialTRE.push_back(Mean(tres(start)));
      auto record = [&](Column & col, const RigidTransformType * estimate, double seconds, double evaluations) {
        const auto e = tres(estimate);
        const bool ok = AllBelow(e, 3.0);
        col.TRE.push_back(e);
        col.Seconds.push_back(seconds);
        col.Evaluations.push_back(evaluations);
        col.Success.push_back(ok);
        if (verbose)
          std::cout << "trial " << t << " " << col.Name << ": start " << initialTRE.back() << " mm -> " << Mean(e)
                    << " mm, " << seconds << " s, " << (ok ? "success" : "failure") << std::endl;
      };
      if (runLC2)
      {
        options.Seed = static_cast<unsigned>(seed + t + 1);
        const auto r = RegisterUltrasoundRigid(c.CT, us, beam, c.Labels, start, options);
        record(lc2, r.Transform, r.Seconds, static_cast<double>(r.Evaluations));
        if (verbose)
        {
          MakeDirectories(work);
          WriteTransformAtomic(r.Transform, work + "/lc2_trial_" + std::to_string(t) + ".tfm");
          WriteTransformAtomic(start, work + "/start_trial_" + std::to_string(t) + ".tfm");
        }
        if (verbose)
          std::cout << "  " << r.StopReason << " -LC2 " << r.MetricInitial << " -> " << r.MetricFinal << std::endl;
      }
      if (runElastix)
      {
        const std::string out = work + "/trial_" + std::to_string(t);
        MakeDirectories(out);
        const std::string t0 = out + "/start.txt";
        WriteElastixEuler(t0, start, us);
        const std::string cmd = "elastix -f " + usFile + " -m " + ctFile + " -fMask " + maskFile + " -p " + paramFile +
                                " -t0 " + t0 + " -out " + out +
                                (threads > 0 ? " -threads " + std::to_string(threads) : "") + " > " + out +
                                "/stdout.txt 2>&1";
        const auto   c0 = std::chrono::steady_clock::now();
        const int    rc = std::system(cmd.c_str());
        const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - c0).count();
        if (rc != 0)
        {
          std::cerr << "elastix failed (" << rc << "): see " << out << "/elastix.log" << std::endl;
          return 1;
        }
        // Result: T(x) = T_opt(T_start(x)) ("Compose"), both Euler transforms about their centres.
        const auto            p = ReadElastixValues(out + "/TransformParameters.0.txt", "TransformParameters");
        const auto            c = ReadElastixValues(out + "/TransformParameters.0.txt", "CenterOfRotationPoint");
        itk::Point<double, 3> centre;
        for (unsigned d = 0; d < 3; ++d)
          centre[d] = c.at(d);
        auto opt = MakeRigidTransform(centre, p.at(0), p.at(1), p.at(2), p.at(3), p.at(4), p.at(5));
        record(elx, ComposeRigid(opt, start), seconds, 0.0);
      }
    }

    // The table (Gill 2009, Table 5.1 layout): per-vertebra TRE mean (std), success, time, evaluations.
    std::ostringstream md;
    md << std::fixed << std::setprecision(2);
    md << "Case " << dir << ": " << initialTRE.size() << " starts, uniform +-10 mm / +-10 deg, seed " << seed
       << "; initial TRE " << Mean(initialTRE) << " (" << StandardDeviation(initialTRE) << ") mm, range "
       << *std::min_element(initialTRE.begin(), initialTRE.end()) << "-"
       << *std::max_element(initialTRE.begin(), initialTRE.end()) << " mm\n\n| method |";
    for (const auto & info : infos)
      md << " " << VertebraName(info.Label, infos) << " TRE (mm) |";
    md << " mean TRE (mm) | success | median time (s) | evaluations |\n|---|";
    for (size_t k = 0; k < infos.size(); ++k)
      md << "---|";
    md << "---|---|---|---|\n";
    for (const Column * col : { &lc2, &elx })
    {
      if (col->TRE.empty())
        continue;
      md << "| " << col->Name << " |";
      for (size_t k = 0; k < infos.size(); ++k)
      {
        std::vector<double> v;
        for (const auto & e : col->TRE)
          v.push_back(e[k]);
        md << " " << Mean(v) << " (" << StandardDeviation(v) << ") |";
      }
      std::vector<double> all;
      size_t              ok = 0;
      for (size_t t = 0; t < col->TRE.size(); ++t)
      {
        all.push_back(Mean(col->TRE[t]));
        ok += col->Success[t] ? 1 : 0;
      }
      md << " " << Mean(all) << " (" << StandardDeviation(all) << ") | " << std::setprecision(1)
         << 100.0 * ok / col->TRE.size() << " % (" << ok << "/" << col->TRE.size() << ") | " << std::setprecision(2)
         << Median(col->Seconds) << " | " << std::setprecision(0) << Median(col->Evaluations) << " |\n"
         << std::setprecision(2);
    }
    std::cout << md.str();
  }
  catch (const std::exception & e)
  {
    std::cerr << "spinereg_us_protocol: " << e.what() << std::endl;
    return 1;
  }
  return 0;
}
