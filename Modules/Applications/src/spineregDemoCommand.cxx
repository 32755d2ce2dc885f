/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
// spinereg demo: generates the built-in phantom and runs every method that the
// build has on it, printing a progress line per stage and a summary table, and
// writing DIR/report.html with pictures.
#include "spineregArguments.h"
#include "spineregReport.h"

#include "itkSpineRegCaseTruth.h"
#include "itkSpineRegDRR.h"
#include "itkSpineRegIO.h"
#include "itkSpineRegPhantomCase.h"
#include "itkRadiativeGaussianRegistration.h"
#include "itkSpineRegGroupwiseRegistration.h"
#include "itkSpineRegUltrasoundRegistration.h"
#include "itkGradientImageSimilarity.h"
#include "itkSpineRegXRayRegistration.h"
#include "itkUltrasoundAcquisitionSimulator.h"
#include "spineregEvaluate.h"

#include "itkImageRegionConstIteratorWithIndex.h"
#include "itkLinearInterpolateImageFunction.h"
#include "itkRadiativeGaussianPriorFit.h"
#include "itkResampleImageFilter.h"
#include "itkSpineRegLabelUtilities.h"
#include "itkSpineRegRigidPose.h"
#ifdef SPINEREG_HAVE_VISUALIZATION
#  include "itkSpineRegSurfaceRendering.h"
#  include "itkSpineRegVertebraSurface.h"
#endif

#include <fstream>
#include <random>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cctype>
#include <chrono>
#include <functional>
#include <cmath>
#include <iomanip>
#include <iostream>
#include <map>

namespace spinereg
{
namespace
{
using namespace itk::spinereg;

double
seconds(std::chrono::steady_clock::time_point t0)
{
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

/** Normalised cross-correlation of two images of the same size. */
double
ncc(const ProjectionImageType * a, const ProjectionImageType * b)
{
  return NormalizedCrossCorrelation(
    a->GetBufferPointer(), b->GetBufferPointer(), a->GetBufferedRegion().GetNumberOfPixels());
}

/** Gradient correlation: mean NCC of the row and column differences. */
double
gradientCorrelation(const ProjectionImageType * a, const ProjectionImageType * b)
{
  const auto    size = a->GetBufferedRegion().GetSize();
  const long    nx = size[0], ny = size[1];
  const float * p = a->GetBufferPointer();
  const float * q = b->GetBufferPointer();
  double        total = 0.0;
  for (int axis = 0; axis < 2; ++axis)
  {
    const long step = axis == 0 ? 1 : nx;
    double     sa = 0, sb = 0, saa = 0, sbb = 0, sab = 0, n = 0;
    for (long y = 0; y + (axis == 1) < ny; ++y)
    {
      for (long x = 0; x + (axis == 0) < nx; ++x)
      {
        const long   k = y * nx + x;
        const double u = p[k + step] - p[k], w = q[k + step] - q[k];
        sa += u;
        sb += w;
        saa += u * u;
        sbb += w * w;
        sab += u * w;
        n += 1;
      }
    }
    const double va = saa - sa * sa / n, vb = sbb - sb * sb / n;
    total += (va > 0 && vb > 0) ? (sab - sa * sb / n) / std::sqrt(va * vb) : 0.0;
  }
  return 0.5 * total;
}

/** The CT resampled through a world-to-CT pose onto a reference grid. */
CTImageType::Pointer
resampleThrough(const CTImageType * ct, const RigidTransformType * pose, const itk::ImageBase<3> * reference)
{
  auto resample = itk::ResampleImageFilter<CTImageType, CTImageType>::New();
  resample->SetInput(ct);
  resample->SetTransform(pose);
  resample->SetInterpolator(itk::LinearInterpolateImageFunction<CTImageType, double>::New());
  resample->SetSize(reference->GetLargestPossibleRegion().GetSize());
  resample->SetOutputOrigin(reference->GetOrigin());
  resample->SetOutputSpacing(reference->GetSpacing());
  resample->SetOutputDirection(reference->GetDirection());
  resample->SetOutputStartIndex(reference->GetLargestPossibleRegion().GetIndex());
  resample->SetDefaultPixelValue(-1000.0f);
  resample->Update();
  return resample->GetOutput();
}

/** A contour drawn over slices: volume on the base grid, threshold, colour. */
struct SliceContour
{
  const CTImageType * Volume;
  double              Threshold;
  unsigned char       R, G, B;
};

/** How one slice is cut and shown (see ExtractSlice). */
struct SliceSpec
{
  unsigned    Normal, Column, Row;
  bool        FlipRows;
  std::string Name;
};

/** The three orthogonal slices of an axis-aligned LPS volume: sagittal
 * (posterior right), coronal and axial (anterior up), superior up. */
std::vector<SliceSpec>
anatomicalSlices()
{
  return { { 0, 1, 2, true, "sagittal" }, { 1, 0, 2, true, "coronal" }, { 2, 0, 1, false, "axial" } };
}

/** Slices of `base` through index `centre`, with contours; grey window
 * [low, high] (percentiles 1-99.5 when low >= high); returns the PNG names. */
std::vector<std::string>
writeSlices(const std::string &               dir,
            const std::string &               prefix,
            const CTImageType *               base,
            const itk::Index<3> &             centre,
            const std::vector<SliceContour> & contours,
            const std::vector<SliceSpec> &    specs,
            double                            low = 0.0,
            double                            high = 0.0)
{
  std::vector<std::string> names;
  for (const auto & s : specs)
  {
    auto slice = ExtractSlice(base, s.Normal, centre[s.Normal], s.Column, s.Row, s.FlipRows);
    auto rgb = low < high ? ToRGBWindow(slice, low, high) : ToRGB(slice, 1.0, 99.5);
    for (const auto & c : contours)
    {
      auto contour = ExtractSlice(c.Volume, s.Normal, centre[s.Normal], s.Column, s.Row, s.FlipRows);
      OverlayEdges(rgb, MaskContour(contour, c.Threshold), 0.5, c.R, c.G, c.B);
    }
    const unsigned    width = static_cast<unsigned>(rgb->GetBufferedRegion().GetSize()[0]);
    const unsigned    height = static_cast<unsigned>(rgb->GetBufferedRegion().GetSize()[1]);
    const std::string name = prefix + "_" + s.Name + ".png";
    WritePNG(Magnify(rgb, std::max(1u, std::min(380u / std::max(1u, width), 380u / std::max(1u, height)))),
             dir + "/" + name);
    names.push_back(name);
  }
  return names;
}

/** Slices of an ultrasound volume in its own index grid, named by anatomy:
 * the index axis closest to the beam is depth (shown downwards, as on a
 * scanner), the remaining one closest to world z is superior-inferior. */
std::vector<SliceSpec>
ultrasoundSlices(const UltrasoundImageType * us, const itk::Vector<double, 3> & beam)
{
  const auto & D = us->GetDirection();
  unsigned     depth = 0;
  for (unsigned a = 1; a < 3; ++a)
  {
    auto dot = [&](unsigned c) { return std::abs(D(0, c) * beam[0] + D(1, c) * beam[1] + D(2, c) * beam[2]); };
    if (dot(a) > dot(depth))
    {
      depth = a;
    }
  }
  unsigned si = depth == 0 ? 1 : 0;
  for (unsigned a = 0; a < 3; ++a)
  {
    if (a != depth && std::abs(D(2, a)) > std::abs(D(2, si)))
    {
      si = a;
    }
  }
  const unsigned lr = 3 - depth - si;
  const bool     depthFlip = (D(0, depth) * beam[0] + D(1, depth) * beam[1] + D(2, depth) * beam[2]) < 0;
  const bool     superiorUp = D(2, si) > 0; // index grows superiorly: flip rows to put it up
  return { { lr, si, depth, depthFlip, "longitudinal" },
           { si, lr, depth, depthFlip, "transverse" },
           { depth, lr, si, superiorUp, "coronal" } };
}

struct SummaryRow
{
  std::string Stage, Result, Time;
};

/** The demo, its files written into `out`; messages name `shown` (the
 * folder the files will be in). Returns the names of the stages that failed. */
std::vector<std::string>
runDemoIn(const Arguments & a, const std::string & out, const std::string & shown)
{
  const std::string        caseDir = out + "/case";
  std::vector<SummaryRow>  summary;
  HtmlReport               report("SpineReg demo on the built-in lumbar-spine phantom");
  ProgressPrinter::Pointer progress = ProgressPrinter::New();

  // 1. The phantom case: CT, labels, biplanar X-rays (independent simulator), truth.
  auto        options = PhantomOptionsFromArguments(a);
  std::string stage;
  options.Progress = [&](const std::string & s, double f) {
    if (s != stage)
    {
      stage = s;
      progress->SetStage("demo", "phantom: " + s);
    }
    progress->Report(f);
  };
  auto t0 = std::chrono::steady_clock::now();
  WritePhantomCase(caseDir, options);
  progress->Done();
  progress->SetStage("demo", "phantom: ultrasound");
  {
    UltrasoundCaseOptions us;
    us.NumberOfWorkUnits = options.NumberOfWorkUnits;
    WriteUltrasoundCase(caseDir, options, us);
  }
  progress->Report(1.0);
  progress->Done();
  summary.push_back({ "phantom (" + options.Preset + ", " + options.Levels + ")",
                      "case written to " + shown + "/case",
                      FormatNumber(seconds(t0), 1) + " s" });
  PrintStatus("demo", "phantom written to " + shown + "/case");

  auto       ct = ReadImage<CTImageType>(caseDir + "/ct.nii.gz", "CT");
  const auto truth = ReadCaseTruth(caseDir + "/truth.json");
  const auto size = ct->GetLargestPossibleRegion().GetSize();
  report.Section("Phantom",
                 "Synthetic lumbar spine " + options.Levels + ", CT " + std::to_string(size[0]) + "x" +
                   std::to_string(size[1]) + "x" + std::to_string(size[2]) + " voxels; X-rays simulated with a " +
                   "polychromatic spectrum, scatter, Poisson noise and detector blur from the analytic anatomy " +
                   "(not from the CT voxels and not with the DRR model).");

  // 2. DRRs at the true pose and at the identity (the uncorrected start).
  report.Section("DRR against the simulated X-rays",
                 "Red: edges of the DRR at the identity pose (where registration starts); green: at the true "
                 "pose. The DRR model (monochromatic line integrals of the CT) differs from the acquisition; "
                 "their correlation at the true pose shows how well it explains the X-ray.");
  std::vector<std::vector<std::string>> drrRows;
  for (const std::string view : { "ap", "lat" })
  {
    progress->SetStage("demo", "DRR " + view);
    const auto geometry = ReadView(caseDir + "/view_" + view + ".json");
    auto       xray = ReadImage<ProjectionImageType>(caseDir + "/xray_" + view + ".mha", "X-ray");
    geometry.CheckImageMatches(xray, "X-ray " + view);
    DRROptions drrOptions;
    drrOptions.NumberOfThreads = static_cast<unsigned>(options.NumberOfWorkUnits);
    t0 = std::chrono::steady_clock::now();
    auto         atTruth = RenderDRR(ct, geometry, truth.Global, drrOptions);
    const double drrSeconds = seconds(t0);
    auto         atIdentity = RenderDRR(ct, geometry, nullptr, drrOptions);
    progress->Report(1.0);
    progress->Done();
    WriteImageAtomic(atTruth.GetPointer(), out + "/drr_" + view + "_truth.mha");
    const double c1 = ncc(atTruth, xray), c0 = ncc(atIdentity, xray);
    const double g1 = gradientCorrelation(atTruth, xray), g0 = gradientCorrelation(atIdentity, xray);
    drrRows.push_back({ view,
                        std::to_string(geometry.GetSize()[0]) + "x" + std::to_string(geometry.GetSize()[1]),
                        FormatNumber(drrSeconds * 1000.0, 0),
                        FormatNumber(c0, 4),
                        FormatNumber(c1, 4),
                        FormatNumber(g0, 4),
                        FormatNumber(g1, 4) });
    summary.push_back({ "DRR " + view,
                        "GC with X-ray: identity " + FormatNumber(g0, 3) + ", truth " + FormatNumber(g1, 3),
                        FormatNumber(drrSeconds * 1000.0, 0) + " ms" });

    auto xrayRGB = ToRGB(xray, 1, 99.5);
    WritePNG(xrayRGB, out + "/xray_" + view + ".png");
    WritePNG(ToRGB(atTruth, 1, 99.5), out + "/drr_" + view + "_truth.png");
    auto overlay = ToRGB(xray, 1, 99.5);
    OverlayEdges(overlay, GradientMagnitude(atIdentity), 0.25, 230, 40, 40);
    OverlayEdges(overlay, GradientMagnitude(atTruth), 0.25, 40, 220, 60);
    WritePNG(overlay, out + "/overlay_" + view + ".png");
    report.Figure(
      { "xray_" + view + ".png", "drr_" + view + "_truth.png", "overlay_" + view + ".png" },
      { "simulated X-ray (" + view + ")", "DRR at the true pose", "DRR edges: identity (red), truth (green)" });
  }
  report.Table(
    { "view", "detector", "DRR time (ms)", "NCC at identity", "NCC at truth", "GC at identity", "GC at truth" },
    drrRows);

  // 3. Registrations from one displaced start (the truth seen through a random
  //    +-8 mm / +-6 deg offset, seeded), each method reporting its TRE.
  auto                                           evalCase = LoadEvaluationCase(caseDir);
  std::vector<ProjectionImageType::ConstPointer> xrays;
  std::vector<itk::XRayViewGeometry>             views;
  for (const std::string v : { "ap", "lat" })
  {
    views.push_back(ReadView(caseDir + "/view_" + v + ".json"));
    xrays.push_back(ReadImage<ProjectionImageType>(caseDir + "/xray_" + v + ".mha", "X-ray").GetPointer());
  }
  itk::Point<double, 3> spineCentre;
  spineCentre.Fill(0.0);
  for (const auto & info : evalCase.Info)
  {
    for (unsigned d = 0; d < 3; ++d)
    {
      spineCentre[d] += info.Centroid[d] / evalCase.Info.size();
    }
  }
  const auto   worldCentre = InvertRigid(truth.Global)->TransformPoint(spineCentre);
  std::mt19937 rng(options.Seed + 101);
  const auto   start = PerturbedStart(truth.Global, worldCentre, 8.0, 6.0, rng);
  auto         meanTRE = [&](const RigidTransformType * t, const std::vector<int> & levels) {
    const auto v = VertebraTREs(evalCase, t, levels);
    double     m = 0;
    for (double e : v)
    {
      m += e / v.size();
    }
    return m;
  };
  const double startTRE = meanTRE(start, {});
  // Per-vertebra TRE of every method (bars), in evalCase.Info order.
  std::vector<std::string>         treSeries{ "start" };
  std::vector<std::vector<double>> treValues{ VertebraTREs(evalCase, start, {}) };
  UltrasoundImageType::Pointer     usImage;
  RigidTransformType::Pointer      usResult;
  GaussianRegistrationResult       gaussian;
  int                              gaussianLevel = 0;
  RigidTransformType::Pointer      vgcResult;
  itk::Vector<double, 3>           usBeam;
  report.Section("Registration",
                 "Every method starts from the same displaced pose (mean TRE " + FormatNumber(startTRE, 1) +
                   " mm over the vertebrae); TRE is the RMS error over the 8 bounding-box corners of each vertebra, "
                   "against the phantom's ground truth.");
  std::vector<std::vector<std::string>> regRows;
  // Convergence of every method: its optimiser's history (evaluations, best
  // value so far), the index of each stage's first entry, and the measure.
  struct MethodConvergence
  {
    std::string                            Name;
    std::vector<std::pair<double, double>> Points;
    std::vector<size_t>                    StageStarts;
    std::string                            Measure;
    double                                 Final;
  };
  std::vector<MethodConvergence> convergence;
  auto                           addConvergence = [&](const std::string &                                        name,
                            const std::vector<std::pair<itk::SizeValueType, double>> & history,
                            const std::vector<size_t> &                                starts,
                            const std::string &                                        measure,
                            double                                                     final) {
    MethodConvergence c{ name, {}, starts, measure, final };
    for (const auto & h : history)
    {
      c.Points.emplace_back(static_cast<double>(h.first), h.second);
    }
    convergence.push_back(c);
  };
  std::vector<std::string> failed;
  auto                     runStage = [&](const std::string & name, const std::function<std::string()> & body) {
    progress->SetStage("demo", name);
    const auto t = std::chrono::steady_clock::now();
    try
    {
      const std::string result = body();
      progress->Report(1.0);
      progress->Done();
      summary.push_back({ name, result, FormatNumber(seconds(t), 1) + " s" });
    }
    catch (const std::exception & e)
    {
      progress->Done("failed");
      failed.push_back(name);
      std::string why = e.what();
      if (const auto * ie = dynamic_cast<const itk::ExceptionObject *>(&e))
      {
        why = ie->GetDescription();
      }
      std::replace(why.begin(), why.end(), '\n', ' ');
      summary.push_back({ name, "failed: " + why.substr(0, 120), FormatNumber(seconds(t), 1) + " s" });
      regRows.push_back({ name, FormatNumber(startTRE, 2), "failed", "-", "-", FormatNumber(seconds(t), 1) });
    }
  };

  // 3a. X-ray: the CT side (gradient volume, and the attenuation image for
  //     VRT) prepared once for every X-ray method, then each method from the
  //     same start; biplanar, and VGC on the AP view alone, which sees only the
  //     in-plane part of the error (its TRE includes the unobservable depth).
  XRayRegistrationOptions xrayOptions;
  xrayOptions.NumberOfThreads = options.NumberOfWorkUnits;
  PreparedXRayCT xrayCT;
  runStage("X-ray CT preparation", [&]() {
    xrayCT = PrepareXRayCT(ct, evalCase.Labels, 0, xrayOptions, true);
    return std::to_string(xrayCT.Volume->Voxels.size()) + " significant voxels (gradient volume for every method)";
  });
  std::vector<itk::Point<double, 3>> xrayTargets; // every vertebra's bounding-box corners, world
  {
    const auto inverse = InvertRigid(truth.Global);
    for (const auto & info : evalCase.Info)
    {
      for (const auto & corner : info.Corners)
      {
        xrayTargets.push_back(inverse->TransformPoint(corner));
      }
    }
  }
  struct XRayRun
  {
    XRayRegistrationMethodEnum Method;
    std::vector<size_t>        Views; // into views / xrays
    std::string                Label;
  };
  // VRT renders a DRR (every ray through the attenuation volume) per
  // evaluation: the demo samples its rays every 2 mm instead of every CT voxel
  // (StepLengthMM; the registration tests and evaluation use the default).
  const double vrtStepMM = 2.0;
  for (const XRayRun & run : { XRayRun{ XRayRegistrationMethodEnum::VRT, { 0, 1 }, "biplanar" },
                               XRayRun{ XRayRegistrationMethodEnum::VGR, { 0, 1 }, "biplanar" },
                               XRayRun{ XRayRegistrationMethodEnum::VGC, { 0, 1 }, "biplanar" },
                               XRayRun{ XRayRegistrationMethodEnum::NormalizedVGC, { 0, 1 }, "biplanar" },
                               XRayRun{ XRayRegistrationMethodEnum::VGC, { 0 }, "AP only" } })
  {
    const std::string method = XRayRegistrationMethodToString(run.Method);
    std::string       upper = method;
    std::transform(upper.begin(), upper.end(), upper.begin(), [](unsigned char ch) { return std::toupper(ch); });
    const std::string name = "X-ray " + upper + " " + run.Label;
    runStage(name, [&]() {
      if (!xrayCT.Volume)
      {
        throw std::runtime_error("no prepared CT (the X-ray CT preparation failed)");
      }
      XRayRegistrationOptions o = xrayOptions;
      if (run.Method == XRayRegistrationMethodEnum::VRT)
      {
        o.StepLengthMM = vrtStepMM;
      }
      std::vector<ProjectionImageType::ConstPointer> runXRays;
      std::vector<itk::XRayViewGeometry>             runViews;
      for (size_t v : run.Views)
      {
        runXRays.push_back(xrays[v]);
        runViews.push_back(views[v]);
      }
      const auto   r = RegisterXRay(xrayCT, runXRays, runViews, run.Method, XRayOptimizerEnum::BestNeighbor, start, o);
      const double tre = meanTRE(r.Transform, {});
      double       inPlane = 0.0;
      for (const auto & view : runViews)
      {
        inPlane +=
          ComputeInPlaneTargetRegistrationError(r.Transform, truth.Global, xrayTargets, view) / runViews.size();
      }
      treSeries.push_back(upper + " " + run.Label);
      treValues.push_back(VertebraTREs(evalCase, r.Transform, {}));
      regRows.push_back({ name,
                          FormatNumber(startTRE, 2),
                          FormatNumber(tre, 2),
                          FormatNumber(inPlane, 2),
                          std::to_string(r.Evaluations),
                          FormatNumber(r.Seconds, 1) });
      addConvergence(name,
                     r.History,
                     std::vector<size_t>(r.HistoryStageStarts.begin(), r.HistoryStageStarts.end()),
                     run.Method == XRayRegistrationMethodEnum::VGC ? "-VGC" : "-gradient correlation",
                     r.MetricFinal);
      if (run.Method == XRayRegistrationMethodEnum::VGC && run.Views.size() == 2)
      {
        // Overlay of DRR edges before (red) and after (green) on the AP X-ray.
        auto before = RenderDRR(ct, views[0], start, DRROptions());
        auto after = RenderDRR(ct, views[0], r.Transform, DRROptions());
        auto overlay = ToRGB(xrays[0], 1, 99.5);
        OverlayEdges(overlay, GradientMagnitude(before), 0.25, 230, 40, 40);
        OverlayEdges(overlay, GradientMagnitude(after), 0.25, 40, 220, 60);
        WritePNG(overlay, out + "/registration_xray_ap.png");
        WriteTransformAtomic(r.Transform, out + "/xray_vgc.tfm");
        vgcResult = r.Transform;
      }
      if (run.Views.size() == 1 && views.size() > 1)
      {
        // The AP-only result seen on the lateral X-ray, which it did not use:
        // its depth error (along the AP rays) shows there.
        auto after = RenderDRR(ct, views[1], r.Transform, DRROptions());
        auto truthDRR = RenderDRR(ct, views[1], truth.Global, DRROptions());
        auto overlay = ToRGB(xrays[1], 1, 99.5);
        OverlayEdges(overlay, GradientMagnitude(truthDRR), 0.25, 60, 120, 255);
        OverlayEdges(overlay, GradientMagnitude(after), 0.25, 40, 220, 60);
        WritePNG(overlay, out + "/registration_xray_lat_aponly.png");
      }
      return "TRE " + FormatNumber(startTRE, 1) + " -> " + FormatNumber(tre, 2) + " mm (in-plane " +
             FormatNumber(inPlane, 2) + "), " + std::to_string(r.Evaluations) + " evaluations";
    });
  }

  // 3b. Ultrasound: rigid LC2, then groupwise (one rigid block per vertebra)
  //     from the rigid result, without the spine model (sigma = 0) and with it.
  if (std::ifstream(caseDir + "/us.json"))
  {
    runStage("ultrasound rigid (LC2)", [&]() {
      auto                               us = ReadImage<UltrasoundImageType>(caseDir + "/us.nii.gz", "ultrasound");
      const auto                         beam = ReadCaseBeamDirection(caseDir);
      UltrasoundRigidRegistrationOptions o;
      o.MaximumNumberOfThreads = options.NumberOfWorkUnits;
      const auto   r = RegisterUltrasoundRigid(ct, us, beam, evalCase.Labels, start, o);
      const double tre = meanTRE(r.Transform, {});
      usImage = us;
      usBeam = beam;
      usResult = r.Transform;
      treSeries.push_back("LC2 rigid (US)");
      treValues.push_back(VertebraTREs(evalCase, r.Transform, {}));
      regRows.push_back({ "ultrasound rigid (LC2)",
                          FormatNumber(startTRE, 2),
                          FormatNumber(tre, 2),
                          "-",
                          std::to_string(r.Evaluations),
                          FormatNumber(r.Seconds, 1) });
      addConvergence("ultrasound rigid (LC2)", r.History, r.HistoryLevelStarts, "-LC2", r.MetricFinal);
      return "TRE " + FormatNumber(startTRE, 1) + " -> " + FormatNumber(tre, 2) + " mm, -LC2 " +
             FormatNumber(r.MetricInitial, 3) + " -> " + FormatNumber(r.MetricFinal, 3);
    });
  }
  if (usImage && usResult)
  {
    const double rigidTRE = meanTRE(usResult, {});
    for (const double sigma : { 0.0, UltrasoundGroupwiseRegistrationOptions().Sigma })
    {
      const std::string name =
        "US groupwise, sigma = " + FormatNumber(sigma, 1) + (sigma > 0 ? " (spine model)" : " (no model)");
      runStage(name, [&]() {
        UltrasoundGroupwiseRegistrationOptions o;
        o.Sigma = sigma;
        o.RigidInitialization = false; // from the LC2 rigid result above
        o.MaximumNumberOfThreads = options.NumberOfWorkUnits;
        const auto          r = RegisterUltrasoundGroupwise(ct, usImage, usBeam, evalCase.Labels, usResult, o);
        std::vector<double> perVertebra;
        for (const auto & info : evalCase.Info)
        {
          const int b = r.Vertebrae->GetBlockOfLabel(info.Label);
          perVertebra.push_back(
            VertebraTREs(evalCase, r.Vertebrae->GetTransform(static_cast<unsigned>(b)), { info.Label }).at(0));
        }
        const double tre = Mean(perVertebra);
        treSeries.push_back("groupwise sigma " + FormatNumber(sigma, 1) + " (US)");
        treValues.push_back(perVertebra);
        regRows.push_back({ name + ", from the LC2 result",
                            FormatNumber(rigidTRE, 2),
                            FormatNumber(tre, 2),
                            "-",
                            std::to_string(r.Evaluations),
                            FormatNumber(r.GroupwiseSeconds, 1) });
        addConvergence("groupwise sigma = " + FormatNumber(sigma, 1), r.History, {}, "-LC2 + sigma E", r.MetricFinal);
        const std::string dir = out + "/groupwise_sigma_" + FormatNumber(sigma, 1);
        MakeDirectories(dir);
        r.Vertebrae->WriteTransforms(dir);
        return "TRE " + FormatNumber(rigidTRE, 2) + " -> " + FormatNumber(tre, 2) + " mm, LC2 " +
               FormatNumber(r.LC2Initial, 3) + " -> " + FormatNumber(r.LC2Final, 3) + ", E " +
               FormatNumber(r.EnergyFinal, 3);
      });
    }
  }

  // 3c. The Gaussian route on the middle vertebra.
  {
    const int         level = evalCase.Info[evalCase.Info.size() / 2].Label;
    const std::string name = "Gaussian route " + VertebraName(level);
    runStage(name, [&]() {
      const auto   r = RegisterGaussian(ct, evalCase.Labels, level, xrays, views, start, GaussianRegistrationOptions());
      const double before = meanTRE(start, { level });
      const double tre = meanTRE(r.Transform, { level });
      gaussian = r;
      gaussianLevel = level;
      auto perVertebra = VertebraTREs(evalCase, r.Transform, {});
      for (size_t k = 0; k < perVertebra.size(); ++k)
      {
        if (evalCase.Info[k].Label != level)
        {
          perVertebra[k] = std::nan("");
        }
      }
      treSeries.push_back("Gaussian route (" + VertebraName(level) + " only)");
      addConvergence(name + ": reconstruction",
                     r.ReconstructionHistory,
                     r.ReconstructionHistoryLevelStarts,
                     "reconstruction loss",
                     r.ReconstructionHistory.empty() ? 0.0 : r.ReconstructionHistory.back().second);
      addConvergence(name + ": 3D/3D", r.History, r.HistoryLevelStarts, "3D/3D metric", r.MetricFinal);
      treValues.push_back(perVertebra);
      regRows.push_back({ name,
                          FormatNumber(before, 2),
                          FormatNumber(tre, 2),
                          "-",
                          std::to_string(r.Evaluations),
                          FormatNumber(r.Seconds, 1) });
      return "TRE " + FormatNumber(before, 1) + " -> " + FormatNumber(tre, 2) + " mm, " +
             std::to_string(r.NumberOfGaussians) + " Gaussians";
    });
  }
  report.Table({ "method", "start TRE (mm)", "final TRE (mm)", "in-plane TRE (mm)", "evaluations", "time (s)" },
               regRows);
  report.Paragraph("In-plane TRE: the part of the error perpendicular to each X-ray's rays (mean over the views "
                   "used), what a view can observe; with the AP view alone the depth along its rays is "
                   "unconstrained. VRT samples its rays every " +
                   FormatNumber(vrtStepMM, 1) +
                   " mm in the demo (the default is the CT's voxel size). The groupwise rows start from the LC2 "
                   "rigid result (their start TRE is its TRE) and their time excludes it; their TRE is each "
                   "vertebra's own transform's.");
  {
    std::vector<std::string> images, captions;
    if (std::ifstream(out + "/registration_xray_ap.png"))
    {
      images.push_back("registration_xray_ap.png");
      captions.push_back("AP X-ray with DRR edges at the start (red) and after biplanar VGC registration (green)");
    }
    if (std::ifstream(out + "/registration_xray_lat_aponly.png"))
    {
      images.push_back("registration_xray_lat_aponly.png");
      captions.push_back("lateral X-ray with DRR edges at the truth (blue) and after VGC on the AP view alone "
                         "(green): the AP view does not see the depth error");
    }
    if (!images.empty())
    {
      report.Figure(images, captions);
    }
  }

  // 4. Per-vertebra errors.
  {
    std::vector<std::string> groups;
    for (const auto & info : evalCase.Info)
    {
      groups.push_back(VertebraName(info.Label));
    }
    report.Section("Per-vertebra error",
                   "TRE of each vertebra (RMS over its 8 bounding-box corners) at the common start and after each "
                   "method; the groupwise methods move each vertebra by its own transform. The Gaussian route "
                   "registers one vertebra only.");
    report.RawFigure(SvgBarChart(groups, treSeries, treValues, "TRE (mm)", 1100, 340),
                     "TRE per vertebra and method (hover a bar for its value)");
  }

  // 5. Convergence: metric against evaluations, from each result's History.
  report.Section("Optimiser convergence",
                 "Best value so far of each optimiser's measure (lower is better, as the optimiser sees it) against "
                 "the number of metric evaluations, from the History of each registration result. Colours and "
                 "dashed lines mark stages (coarse-to-fine levels) whose measure differs (smoothing, grid, voxel "
                 "set), so values compare within a stage only.");
  {
    std::vector<std::string>              plots, captions;
    std::vector<std::vector<std::string>> rows;
    for (const auto & c : convergence)
    {
      plots.push_back(SvgConvergencePlot(c.Name, c.Points, c.StageStarts, "metric evaluations", c.Measure));
      captions.push_back(c.Name + ": " + std::to_string(c.StageStarts.empty() ? 1 : c.StageStarts.size()) +
                         " stage(s), " + std::to_string(c.Points.size()) + " records");
      rows.push_back({ c.Name,
                       c.Measure,
                       c.Points.empty() ? "-" : FormatNumber(c.Points.front().second, 4),
                       FormatNumber(c.Final, 4),
                       c.Points.empty() ? "-" : FormatNumber(c.Points.back().first, 0) });
    }
    report.RawFigures(plots, captions);
    report.Table({ "method", "measure", "first record", "final value", "evaluations" }, rows);
  }
  // 6. Ultrasound slices with CT bone contours before and after.
  if (usImage && usResult)
  {
    runStage("ultrasound slices", [&]() {
      const auto    beforeCT = resampleThrough(ct, start, usImage);
      const auto    afterCT = resampleThrough(ct, usResult, usImage);
      const auto    truthCT = resampleThrough(ct, truth.Global, usImage);
      itk::Index<3> centre;
      usImage->TransformPhysicalPointToIndex(worldCentre, centre);
      const double bone = 250.0;
      const auto   names = writeSlices(
        out,
        "us_slices",
        usImage,
        centre,
        { { beforeCT, bone, 230, 40, 40 }, { truthCT, bone, 60, 120, 255 }, { afterCT, bone, 40, 220, 60 } },
        ultrasoundSlices(usImage, usBeam));
      report.Section("Ultrasound with CT bone contours",
                     "Three orthogonal slices of the ultrasound volume through the spine's centre, with the contour "
                     "of the CT's bone (> 250 HU) resampled through the start pose (red), the true pose (blue) and "
                     "the LC2 rigid result (green).");
      report.Figure(names,
                    { "longitudinal: along the spine, depth downwards",
                      "transverse: across the spine, depth downwards",
                      "coronal: at the spine's depth, superior up" });
      return "3 slices";
    });
  }

  // 7. Gaussian reconstruction beside the truth.
  if (gaussian.Reconstruction)
  {
    runStage("reconstruction slices", [&]() {
      const auto * pose = truth.Vertebrae.count(gaussianLevel) ? truth.Vertebrae.at(gaussianLevel).GetPointer()
                                                               : truth.Global.GetPointer();
      GaussianRegistrationOptions go;
      auto target = ComputeVertebraAttenuation(ct, evalCase.Labels, gaussianLevel, go.PriorFit.MuWater, 4.0, 0.0);
      auto resample = itk::ResampleImageFilter<DensityImageType, DensityImageType>::New();
      resample->SetInput(target);
      resample->SetTransform(pose);
      resample->SetInterpolator(itk::LinearInterpolateImageFunction<DensityImageType, double>::New());
      resample->SetOutputParametersFromImage(gaussian.Reconstruction);
      resample->SetDefaultPixelValue(0.0f);
      resample->Update();
      DensityImageType::Pointer truthVolume = resample->GetOutput();
      WriteImageAtomic(gaussian.Reconstruction.GetPointer(), out + "/gaussian_reconstruction.nii.gz");
      WriteImageAtomic(truthVolume.GetPointer(), out + "/gaussian_truth.nii.gz");
      const double psnr = ComputeImagePSNR(gaussian.Reconstruction, truthVolume);
      const double ssim = ComputeImageSSIM(gaussian.Reconstruction, truthVolume);
      float        high = 0.0f;
      for (size_t k = 0; k < truthVolume->GetBufferedRegion().GetNumberOfPixels(); ++k)
      {
        high = std::max(high, truthVolume->GetBufferPointer()[k]);
      }
      const auto    size = gaussian.Reconstruction->GetLargestPossibleRegion().GetSize();
      itk::Index<3> centre;
      for (unsigned d = 0; d < 3; ++d)
      {
        centre[d] = static_cast<itk::IndexValueType>(size[d] / 2);
      }
      const auto rec =
        writeSlices(out, "gaussian_reconstruction", gaussian.Reconstruction, centre, {}, anatomicalSlices(), 0.0, high);
      const auto tru = writeSlices(out, "gaussian_truth", truthVolume, centre, {}, anatomicalSlices(), 0.0, high);
      report.Section("Gaussian reconstruction of " + VertebraName(gaussianLevel),
                     "Central slices of the voxelized reconstruction from the two X-rays (top) and of the truth, the "
                     "CT vertebra's attenuation above water seen through the true pose on the same world grid "
                     "(bottom), on one grey scale. PSNR " +
                       FormatNumber(psnr, 2) + " dB, SSIM " + FormatNumber(ssim, 3) + "; " +
                       std::to_string(gaussian.NumberOfGaussians) + " Gaussians.");
      report.Figure(rec, { "reconstruction, sagittal", "reconstruction, coronal", "reconstruction, axial" });
      report.Figure(tru, { "truth, sagittal", "truth, coronal", "truth, axial" });
      return "PSNR " + FormatNumber(psnr, 1) + " dB, SSIM " + FormatNumber(ssim, 3);
    });
  }

  // 8. 3D: vertebra surfaces in world space and off-screen renderings.
#ifdef SPINEREG_HAVE_VISUALIZATION
  if (vgcResult)
  {
    runStage("3D surfaces and renderings", [&]() {
      const auto ctSurfaces = ExtractVertebraSurfaces(evalCase.Labels);
      MakeDirectories(out + "/surfaces");
      std::vector<SurfaceMesh> registered, atStart, atTruth, atUS;
      for (const auto & s : ctSurfaces)
      {
        registered.push_back(SurfaceToWorld(s, vgcResult));
        atStart.push_back(SurfaceToWorld(s, start));
        atTruth.push_back(SurfaceToWorld(s, truth.Global));
        if (usResult)
        {
          atUS.push_back(SurfaceToWorld(s, usResult));
        }
        const std::string base = out + "/surfaces/" + VertebraName(s.Label) + "_xray_vgc";
        WriteSurface(registered.back(), base + ".vtp");
        WriteSurface(registered.back(), base + ".stl");
      }
      std::string why;
      report.Section("3D: registered vertebrae",
                     "Vertebra surfaces from the label map (discrete flying edges, windowed-sinc smoothing, quadric "
                     "decimation) placed in the X-ray world by the biplanar VGC result (the inverse of its "
                     "world-to-CT transform): surfaces/<level>_xray_vgc.vtp and .stl open in ParaView or 3D Slicer "
                     "in the X-rays' world frame.");
      if (!OffScreenRenderingAvailable(&why))
      {
        report.Paragraph("3D renderings skipped: " + why + ".");
        return std::to_string(ctSurfaces.size()) + " surfaces written, no renderings (" + why + ")";
      }
      const std::array<double, 3> colours[] = {
        { { 0.90, 0.55, 0.45 } }, { { 0.55, 0.75, 0.90 } }, { { 0.60, 0.85, 0.55 } },
        { { 0.90, 0.80, 0.45 } }, { { 0.75, 0.60, 0.90 } }, { { 0.55, 0.85, 0.80 } },
      };
      auto scene = [&](const std::vector<SurfaceMesh> & meshes, double opacity) {
        std::vector<RenderedSurface> s;
        for (size_t k = 0; k < meshes.size(); ++k)
        {
          RenderedSurface r;
          r.Mesh = &meshes[k];
          r.Colour = colours[k % 6];
          r.Opacity = opacity;
          s.push_back(r);
        }
        return s;
      };
      const auto     apCamera = CameraFromXRayView(views[0]);
      const auto     size = views[0].GetSize();
      const unsigned w = 380, h = static_cast<unsigned>(std::lround(380.0 * size[1] / size[0]));
      WritePNG(RenderScene(scene(atStart, 1.0), {}, apCamera, w, h), out + "/render_ap_start.png");
      WritePNG(RenderScene(scene(registered, 1.0), {}, apCamera, w, h), out + "/render_ap_vgc.png");
      report.Figure({ "xray_ap.png", "render_ap_start.png", "render_ap_vgc.png" },
                    { "AP X-ray",
                      "vertebrae at the start pose, seen from the AP source",
                      "vertebrae after biplanar VGC, seen from the AP source (compare with the X-ray)" });
      if (usImage && usResult)
      {
        // Bright ultrasound echoes (the top 0.2% of the field of view) as the
        // ultrasound's view of the bone surface, in the ultrasound world.
        std::vector<float> values;
        const float *      p = usImage->GetBufferPointer();
        const size_t       n = usImage->GetBufferedRegion().GetNumberOfPixels();
        for (size_t k = 0; k < n; ++k)
        {
          if (p[k] > 0.0f)
          {
            values.push_back(p[k]);
          }
        }
        RenderedPoints echoes;
        if (!values.empty())
        {
          std::nth_element(
            values.begin(), values.begin() + static_cast<long>(0.998 * (values.size() - 1)), values.end());
          const float threshold = values[static_cast<size_t>(0.998 * (values.size() - 1))];
          itk::ImageRegionConstIteratorWithIndex<UltrasoundImageType> it(usImage, usImage->GetBufferedRegion());
          for (; !it.IsAtEnd(); ++it)
          {
            if (it.Get() >= threshold && it.Get() > 0.0f)
            {
              itk::Point<double, 3> q;
              usImage->TransformIndexToPhysicalPoint(it.GetIndex(), q);
              echoes.Points.push_back(q);
            }
          }
        }
        echoes.Colour = { { 0.85, 0.1, 0.1 } };
        echoes.PointSize = 3.0;
        // Camera on the probe's side, looking along the beam at the spine.
        RenderCamera probe;
        probe.FocalPoint = worldCentre;
        itk::Vector<double, 3> beam = usBeam;
        beam.Normalize();
        for (unsigned d = 0; d < 3; ++d)
        {
          probe.Position[d] = worldCentre[d] - 500.0 * beam[d];
        }
        // Up: the world axis least aligned with the beam, made orthogonal to it.
        itk::Vector<double, 3> up;
        up.Fill(0.0);
        unsigned axis = 0;
        for (unsigned d = 1; d < 3; ++d)
        {
          if (std::abs(beam[d]) < std::abs(beam[axis]))
          {
            axis = d;
          }
        }
        up[axis] = 1.0;
        up -= (up * beam) * beam;
        probe.ViewUp = up;
        probe.ViewAngleDegrees = 20.0;
        WritePNG(RenderScene(scene(atTruth, 0.6), { echoes }, probe, 380, 380), out + "/render_us_truth.png");
        WritePNG(RenderScene(scene(atUS, 0.6), { echoes }, probe, 380, 380), out + "/render_us_lc2.png");
        report.Section("3D: ultrasound bone echoes against the CT surfaces",
                       "Red points: the brightest voxels of the ultrasound's field of view (its top 0.2%, with every "
                       "voxel tied at the top value of the 8-bit image: " +
                         std::to_string(echoes.Points.size()) +
                         " voxels, bone echoes and saturated speckle), seen from the probe's side along the beam; "
                         "the CT vertebra "
                         "surfaces placed by the true pose (left) and by the LC2 rigid result (right).");
        report.Figure({ "render_us_truth.png", "render_us_lc2.png" },
                      { "CT surfaces at the true pose", "CT surfaces at the LC2 rigid result" });
      }
      return std::to_string(ctSurfaces.size()) + " surfaces written, renderings done";
    });
  }
#else
  report.Section("3D",
                 "This spinereg was built without the Visualization module (VTK 9 not found): no surfaces "
                 "or 3D renderings.");
#endif

  report.Section("Summary");
  std::vector<std::vector<std::string>> rows;
  for (const auto & r : summary)
  {
    rows.push_back({ r.Stage, r.Result, r.Time });
  }
  report.Table({ "stage", "result", "time" }, rows);
  report.Write(out + "/report.html");

  size_t stageWidth = 0, resultWidth = 0;
  for (const auto & r : summary)
  {
    stageWidth = std::max(stageWidth, r.Stage.size());
    resultWidth = std::max(resultWidth, r.Result.size());
  }
  std::cout << "\nSummary\n";
  for (const auto & r : summary)
  {
    std::cout << "  " << std::left << std::setw(static_cast<int>(stageWidth + 2)) << r.Stage
              << std::setw(static_cast<int>(resultWidth + 2)) << r.Result << r.Time << "\n";
  }
  return failed;
}

int
runDemo(const Arguments & a)
{
  const std::string        out = a.Get("out", "demo-output");
  std::vector<std::string> failed;
  // Everything goes to a temporary folder renamed at the end: a demo that
  // stops half-way leaves no half-written folder.
  WriteDirectoryAtomic(out, [&](const std::string & folder) { failed = runDemoIn(a, folder, out); });
  std::cout << "\nspinereg demo: report written to " << out << "/report.html" << std::endl;
  if (!failed.empty())
  {
    std::string names;
    for (const auto & f : failed)
    {
      names += (names.empty() ? "" : ", ") + f;
    }
    std::cerr << "spinereg demo: error: " << failed.size() << " stage" << (failed.size() > 1 ? "s" : "")
              << " failed: " << names << " (see " << out << "/report.html)" << std::endl;
    return 1;
  }
  return 0;
}
} // namespace

void
AddDemoCommand(CommandList & commands)
{
  Command c;
  c.Name = "demo";
  c.Synopsis = "Generate the built-in phantom, run every method on it, write DIR/report.html.";
  c.Options = PhantomOptionSpecs();
  c.Options.insert(c.Options.begin(), { "out", "DIR", "output directory", false, false, "demo-output" });
  c.Run = runDemo;
  commands.push_back(c);
}

} // namespace spinereg
