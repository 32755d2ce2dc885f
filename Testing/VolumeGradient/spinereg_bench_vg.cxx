/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
// Benchmarks and the random-start protocol of the volume-gradient methods on
// a phantom case (Wein et al. 2005):
//
//   spinereg_bench_vg [--data DIR | --preset full|small --out DIR] [--trials N]
//                     [--range MM_AND_DEG] [--threads T] [--methods vgc,nvgc,vgr,vrt]
//                     [--fraction F] [--plastimatch] [--seed S] [--no-protocol]
//
// Prints: gradient-volume build time and memory (voxel list, octree, dense);
// the cost of one VGC evaluation against the number of significant voxels;
// one Siddon DRR of the full CT and detector (Projection module) and, with
// --plastimatch, one `plastimatch drr -i exact` of the same CT and detector;
// VGR against VRT evaluations; single-view VGC and biplanar VGR registration
// times; and the protocol table (mean/std translation and rotation errors,
// mTRE, success rate mTRE < 2 mm, median time, evaluations).
#include "itkGradientVolumeFilter.h"
#include "itkSpineRegCaseTruth.h"
#include "itkSpineRegDRR.h"
#include "itkSpineRegEvaluationStatistics.h"
#include "itkSpineRegIO.h"
#include "itkSpineRegLabelUtilities.h"
#include "itkSpineRegPhantomCase.h"
#include "itkSpineRegRigidPose.h"
#include "itkSpineRegXRayRegistration.h"
#include "itkVolumeGradientImageToImageMetric.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <ctime>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <random>
#include <sstream>

using namespace itk::spinereg;
using Clock = std::chrono::steady_clock;

namespace
{
double
Seconds(Clock::time_point a)
{
  return std::chrono::duration<double>(Clock::now() - a).count();
}

/** The upper middle value for an even count (this program's tables; the
 * Evaluation module's Median averages the two middle values). */
double
UpperMedian(std::vector<double> v)
{
  std::sort(v.begin(), v.end());
  return v.empty() ? 0.0 : v[v.size() / 2];
}

struct Case
{
  CTImageType::Pointer                           ct;
  LabelImageType::Pointer                        labels;
  std::vector<ProjectionImageType::ConstPointer> xrays;
  std::vector<itk::XRayViewGeometry>             views;
  CaseTruth                                      truth;
};

Case
LoadCase(const std::string & dir)
{
  Case c;
  c.ct = ReadImage<CTImageType>(dir + "/ct.nii.gz", "CT");
  c.labels = ReadImage<LabelImageType>(dir + "/labels.nii.gz", "labels");
  for (const char * n : { "ap", "lat" })
  {
    c.xrays.emplace_back(ReadImage<ProjectionImageType>(dir + "/xray_" + n + ".mha", "X-ray").GetPointer());
    c.views.push_back(itk::XRayViewGeometry::ReadJSON(dir + "/view_" + n + ".json"));
  }
  c.truth = ReadCaseTruthDirectory(dir);
  return c;
}

itk::GradientVolume::Pointer
BuildGradientVolume(const Case & c, double fraction, unsigned threads, bool keepMu, double * seconds)
{
  auto t = Clock::now();
  auto f = itk::GradientVolumeFilter::New();
  f->SetInput(c.ct);
  // as RegisterXRay(): bone window, every labelled vertebra (dilated by 2 voxels)
  const XRayRegistrationOptions defaults;
  f->SetWindowMinimum(defaults.WindowMinimumHU);
  f->SetWindowMaximum(defaults.WindowMaximumHU);
  f->SetMaskImage(c.labels);
  f->SetMaskLabel(0);
  f->SetMaskDilationRadius(defaults.MaskDilationRadius);
  f->SetThresholdValue(fraction);
  f->SetKeepAttenuationImage(keepMu);
  f->SetNumberOfWorkUnits(threads);
  f->Update();
  if (seconds)
    *seconds = Seconds(t);
  return f->GetGradientVolume();
}

itk::VolumeGradientImageToImageMetric::Pointer
MakeMetric(const Case &                                    c,
           const itk::GradientVolume *                     gv,
           itk::VolumeGradientImageToImageMetric::ModeEnum mode,
           unsigned                                        nViews,
           unsigned                                        shrink,
           unsigned                                        threads)
{
  auto m = itk::VolumeGradientImageToImageMetric::New();
  m->SetGradientVolume(gv);
  auto T = RigidTransformType::New();
  T->SetFixedParameters(c.truth.Global->GetFixedParameters());
  T->SetParameters(c.truth.Global->GetParameters());
  m->SetTransform(T);
  m->SetMode(mode);
  m->SetDetectorShrinkFactor(shrink);
  m->SetNumberOfWorkUnits(threads);
  for (unsigned v = 0; v < nViews; ++v)
    m->AddView(c.views[v], c.xrays[v]);
  m->Initialize();
  return m;
}

double
TimeEvaluation(const itk::VolumeGradientImageToImageMetric * m, unsigned threads, unsigned repeats)
{
  std::vector<double> t;
  auto                p = m->GetParameters();
  for (unsigned r = 0; r < repeats; ++r)
  {
    auto q = p;
    q[3] += 0.01 * r;
    auto          a = Clock::now();
    const clock_t c = std::clock();
    (void)m->EvaluateAt(q, threads);
    // one thread: the processor time (what an idle core takes; the wall clock
    // on a shared, busy machine overstates it); several: the wall clock
    t.push_back(threads == 1 ? static_cast<double>(std::clock() - c) / CLOCKS_PER_SEC : Seconds(a));
  }
  return UpperMedian(t);
}

double
RunPlastimatch(const Case & c, const std::string & work, unsigned threads)
{
  const std::string ctFile = work + "/ct.mha";
  WriteImageAtomic(c.ct.GetPointer(), ctFile);
  const auto & v = c.views[0];
  // AP view of FromCArm: source at iso - SAD y, detector u = +x, v = -z.
  const double sad = v.GetSource().EuclideanDistanceTo(v.GetDetectorCenter()) -
                     (v.GetDetectorCenter() - v.GetSource()) * v.GetDetectorNormal() * 0.0;
  (void)sad;
  const auto   n = v.GetDetectorNormal();
  const double sid = v.GetSourceToDetectorDistance();
  // isocentre: the foot of the principal ray at the SAD used by the phantom (750 mm)
  const double          sadMM = 750.0;
  itk::Point<double, 3> iso = v.GetSource() + n * sadMM;
  std::ostringstream    cmd;
  cmd << "OMP_NUM_THREADS=" << threads << " plastimatch drr -i exact -P preprocess -t raw -A cpu --sad " << sadMM
      << " --sid " << sid << " -r \"" << v.GetSize()[1] << " " << v.GetSize()[0] << "\" -z \""
      << v.GetSize()[1] * v.GetSpacing()[1] << " " << v.GetSize()[0] * v.GetSpacing()[0] << "\" -n \"" << -n[0] << " "
      << -n[1] << " " << -n[2] << "\" --vup \"0 0 1\" -o \"" << iso[0] << " " << iso[1] << " " << iso[2] << "\" -O "
      << work << "/plm " << ctFile << " > " << work << "/plastimatch.log 2>&1";
  std::cout << "  " << cmd.str() << std::endl;
  auto t = Clock::now();
  if (std::system(cmd.str().c_str()) != 0)
  {
    std::cout << "  plastimatch failed, see " << work << "/plastimatch.log" << std::endl;
    return -1.0;
  }
  const double  wall = Seconds(t);
  std::ifstream log(work + "/plastimatch.log");
  std::string   line;
  double        total = -1.0;
  while (std::getline(log, line))
  {
    if (line.rfind("Total time:", 0) == 0)
      total = std::atof(line.c_str() + 11);
  }
  std::cout << "  plastimatch drr -i exact: \"Total time\" " << total << " s, whole command " << wall << " s"
            << std::endl;
  return total > 0 ? total : wall;
}
} // namespace

int
main(int argc, char * argv[])
{
  std::string data, out = (std::filesystem::temp_directory_path() / "spinereg_bench_vg").string(), preset = "full",
                    methodsArg = "vgc,nvgc,vgr,vrt";
  unsigned trials = 20, threads = 2, seed = 1;
  double   range = 10.0, fraction = XRayRegistrationOptions().SignificantVoxelFraction;
  bool     plastimatch = false, protocol = true;
  for (int i = 1; i < argc; ++i)
  {
    const std::string a = argv[i];
    auto              next = [&]() -> std::string {
      if (i + 1 >= argc)
      {
        std::cerr << a << " needs a value" << std::endl;
        std::exit(2);
      }
      return argv[++i];
    };
    if (a == "--data")
      data = next();
    else if (a == "--out")
      out = next();
    else if (a == "--preset")
      preset = next();
    else if (a == "--trials")
      trials = std::stoi(next());
    else if (a == "--range")
      range = std::stod(next());
    else if (a == "--threads")
      threads = std::stoi(next());
    else if (a == "--methods")
      methodsArg = next();
    else if (a == "--fraction")
      fraction = std::stod(next());
    else if (a == "--seed")
      seed = std::stoi(next());
    else if (a == "--plastimatch")
      plastimatch = true;
    else if (a == "--no-protocol")
      protocol = false;
    else
    {
      std::cerr << "unknown option " << a << std::endl;
      return 2;
    }
  }
  try
  {
    if (data.empty())
    {
      MakeDirectories(out);
      PhantomCaseOptions o;
      o.Preset = preset;
      o.Seed = seed;
      o.NumberOfWorkUnits = threads;
      auto t = Clock::now();
      WritePhantomCase(out, o);
      std::cout << "phantom case (" << preset << ") written to " << out << " in " << Seconds(t) << " s" << std::endl;
      data = out;
    }
    const Case c = LoadCase(data);
    const auto sz = c.ct->GetLargestPossibleRegion().GetSize();
    std::cout << "CT " << sz << " spacing " << c.ct->GetSpacing() << "; detector " << c.views[0].GetSize() << " at "
              << c.views[0].GetSpacing() << " mm; threads " << threads << std::endl;

    // --- gradient volume and memory
    double tgv = 0;
    auto   gv = BuildGradientVolume(c, fraction, threads, true, &tgv);
    std::cout << "\n## Gradient volume (fraction " << fraction << ")\n"
              << "build " << tgv << " s; significant voxels " << gv->Voxels.size() << " of " << sz[0] * sz[1] * sz[2]
              << "; voxel list " << gv->GetVoxelListMemorySize() / 1048576.0 << " MiB, octree "
              << gv->Octree.GetMemorySize() / 1048576.0 << " MiB (level-0 empty fraction "
              << gv->Octree.GetEmptyFraction() << "), dense gradient " << gv->DenseGradientMemorySize / 1048576.0
              << " MiB" << std::endl;

    // --- VGC cost against the number of voxels
    std::cout << "\n## VGC evaluation cost against significant voxels (one view, 1 thread, CPU time)\n"
              << "| fraction | voxels | ms per evaluation | ns per voxel |\n|---|---|---|---|\n";
    for (double f : { 0.01, 0.02, 0.05, 0.1, 0.15, 0.3 })
    {
      auto   g = BuildGradientVolume(c, f, threads, false, nullptr);
      auto   m = MakeMetric(c, g, itk::VolumeGradientImageToImageMetric::ModeEnum::VGC, 1, 1, 1);
      double t = TimeEvaluation(m, 1, 21);
      std::cout << "| " << f << " | " << g->Voxels.size() << " | " << t * 1e3 << " | " << t * 1e9 / g->Voxels.size()
                << " |" << std::endl;
    }
    auto   vgc = MakeMetric(c, gv, itk::VolumeGradientImageToImageMetric::ModeEnum::VGC, 1, 1, threads);
    double tVGC = TimeEvaluation(vgc, threads, 21);

    // --- DRR references
    std::cout << "\n## One DRR of the full CT and detector vs one VGC evaluation" << std::endl;
    DRROptions dro;
    dro.NumberOfThreads = threads;
    std::vector<double> td;
    for (int r = 0; r < 3; ++r)
    {
      auto t = Clock::now();
      auto d = RenderDRR(c.ct, c.views[0], c.truth.Global, dro);
      td.push_back(Seconds(t));
    }
    const double tDRR = UpperMedian(td);
    std::cout << "  Projection RenderDRR (Siddon) " << tDRR << " s (median of 3, the first includes its cache)"
              << std::endl;
    std::cout << "  VGC evaluation " << tVGC * 1e3 << " ms (" << threads << " threads): " << tDRR / tVGC
              << "x faster than our Siddon DRR" << std::endl;
    if (plastimatch)
    {
      const double tp = RunPlastimatch(c, data, threads);
      if (tp > 0)
        std::cout << "  VGC evaluation is " << tp / tVGC << "x faster than plastimatch drr -i exact (target >= 100x)"
                  << std::endl;
    }

    // --- VGR vs VRT
    std::cout << "\n## VGR against VRT (one view, " << threads << " threads, step = smallest CT spacing)\n"
              << "| detector | VRT ms | VGR ms | VGR no octree ms | VRT / VGR |\n|---|---|---|---|---|\n";
    for (unsigned shrink : { 1u, 2u, 4u })
    {
      auto vrt = MakeMetric(c, gv, itk::VolumeGradientImageToImageMetric::ModeEnum::VRT, 1, shrink, threads);
      auto vgr = MakeMetric(c, gv, itk::VolumeGradientImageToImageMetric::ModeEnum::VGR, 1, shrink, threads);
      auto vgr0 = MakeMetric(c, gv, itk::VolumeGradientImageToImageMetric::ModeEnum::VGR, 1, shrink, threads);
      vgr0->SetUseOctree(false);
      const unsigned reps = shrink == 1 ? 3 : 7;
      double         a = TimeEvaluation(vrt, threads, reps), b = TimeEvaluation(vgr, threads, reps),
             b0 = TimeEvaluation(vgr0, threads, reps);
      std::cout << "| " << c.views[0].GetSize()[0] / shrink << "^2 | " << a * 1e3 << " | " << b * 1e3 << " | "
                << b0 * 1e3 << " | " << a / b << " |" << std::endl;
    }

    // --- protocol
    std::vector<std::string> methods;
    {
      std::stringstream ss(methodsArg);
      std::string       m;
      while (std::getline(ss, m, ','))
        methods.push_back(m);
    }
    PointListType corners;
    for (const auto & li : ComputeLabelInfo(c.labels))
      corners.insert(corners.end(), li.Corners.begin(), li.Corners.end());
    itk::Point<double, 3> centroidCT;
    centroidCT.Fill(0.0);
    for (const auto & p : corners)
      for (unsigned d = 0; d < 3; ++d)
        centroidCT[d] += p[d] / corners.size();
    const auto    truth = c.truth.Global;
    const auto    centreWorld = InvertRigid(truth)->TransformPoint(centroidCT);
    PointListType worldCorners;
    for (const auto & p : corners)
      worldCorners.push_back(InvertRigid(truth)->TransformPoint(p));
    if (!protocol)
      return 0;
    std::cout
      << "\n## Protocol: " << trials << " random starts, uniform +-" << range << " mm / +-" << range
      << " deg per parameter (seed " << seed << "), success = mTRE < 2 mm\n"
      << "| method | views | trans mm mean (std) | rot deg mean (std) | mTRE mm mean (std) | success | in-plane "
         "TRE mm mean (std) | in-plane success | median s (CT prepared once) "
         "| mean evaluations |\n|---|---|---|---|---|---|---|---|---|---|"
      << std::endl;
    for (const auto & mname : methods)
    {
      const auto method = XRayRegistrationMethodFromString(mname);
      // The CT is prepared once per method (VRT also keeps the attenuation image).
      XRayRegistrationOptions po;
      po.NumberOfThreads = threads;
      po.SignificantVoxelFraction = fraction;
      const auto prepared = PrepareXRayCT(
        c.ct, c.labels, 0, po, method == XRayRegistrationMethodEnum::VRT, method == XRayRegistrationMethodEnum::VGR);
      for (unsigned nViews : { 1u, 2u })
      {
        std::mt19937                           rng(seed * 7919 + nViews);
        std::uniform_real_distribution<double> uni(-1.0, 1.0);
        std::vector<double>                    te, re, tre, secs, evals, inplane;
        unsigned                               ok = 0, okInPlane = 0;
        for (unsigned t = 0; t < trials; ++t)
        {
          const double                                   d2r = M_PI / 180.0;
          auto                                           off = MakeRigidTransform(centreWorld,
                                        range * d2r * uni(rng),
                                        range * d2r * uni(rng),
                                        range * d2r * uni(rng),
                                        range * uni(rng),
                                        range * uni(rng),
                                        range * uni(rng));
          auto                                           init = ComposeRigid(truth, off);
          std::vector<ProjectionImageType::ConstPointer> xr(c.xrays.begin(), c.xrays.begin() + nViews);
          std::vector<itk::XRayViewGeometry>             vw(c.views.begin(), c.views.begin() + nViews);
          auto         r = RegisterXRay(prepared, xr, vw, method, XRayOptimizerEnum::BestNeighbor, init, po);
          const auto   e = ComputeRigidPoseError(r.Transform, truth, centreWorld);
          const double m = ComputeTargetRegistrationError(r.Transform, truth, corners);
          double       ip = 0;
          for (const auto & v : vw)
            ip += ComputeInPlaneTargetRegistrationError(r.Transform, truth, worldCorners, v) / vw.size();
          te.push_back(e.TranslationMM);
          re.push_back(e.RotationDegrees);
          tre.push_back(m);
          inplane.push_back(ip);
          secs.push_back(r.Seconds);
          evals.push_back(static_cast<double>(r.Evaluations));
          ok += m < 2.0 ? 1 : 0;
          okInPlane += ip < 2.0 ? 1 : 0;
        }
        std::cout << std::fixed << std::setprecision(2) << "| " << mname << " | " << nViews << " | " << Mean(te) << " ("
                  << StandardDeviation(te) << ") | " << Mean(re) << " (" << StandardDeviation(re) << ") | " << Mean(tre)
                  << " (" << StandardDeviation(tre) << ") | " << 100.0 * ok / trials << "% | " << Mean(inplane) << " ("
                  << StandardDeviation(inplane) << ") | " << 100.0 * okInPlane / trials << "% | "
                  << std::setprecision(3) << UpperMedian(secs) << " | " << std::setprecision(0) << Mean(evals) << " |"
                  << std::defaultfloat << std::endl;
      }
    }
  }
  catch (const itk::ExceptionObject & e)
  {
    std::cerr << "spinereg_bench_vg: " << e.GetDescription() << std::endl;
    return 1;
  }
  return 0;
}
