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
#include "itkSpineRegUltrasoundRegistration.h"
#include "itkGradientImageSimilarity.h"
#include "itkSpineRegXRayRegistration.h"
#include "itkUltrasoundAcquisitionSimulator.h"
#include "spineregEvaluate.h"

#include <fstream>
#include <random>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <chrono>
#include <functional>
#include <cmath>
#include <iomanip>
#include <iostream>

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

struct SummaryRow
{
  std::string Stage, Result, Time;
};

int
runDemo(const Arguments & a)
{
  const std::string out = a.Get("out", "demo-output");
  MakeDirectories(out);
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
                      "case written to " + caseDir,
                      FormatNumber(seconds(t0), 1) + " s" });
  PrintStatus("demo", "phantom written to " + caseDir);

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
  report.Section("Registration",
                 "Every method starts from the same displaced pose (mean TRE " + FormatNumber(startTRE, 1) +
                   " mm over the vertebrae); TRE is the RMS error over the 8 bounding-box corners of each vertebra, "
                   "against the phantom's ground truth.");
  std::vector<std::vector<std::string>> regRows;
  auto runStage = [&](const std::string & name, const std::function<std::string()> & body) {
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
      std::string why = e.what();
      if (const auto * ie = dynamic_cast<const itk::ExceptionObject *>(&e))
      {
        why = ie->GetDescription();
      }
      std::replace(why.begin(), why.end(), '\n', ' ');
      summary.push_back({ name, "failed: " + why.substr(0, 120), FormatNumber(seconds(t), 1) + " s" });
      regRows.push_back({ name, FormatNumber(startTRE, 2), "failed", "-", FormatNumber(seconds(t), 1) });
    }
  };
  for (const auto method : { XRayRegistrationMethodEnum::VGC, XRayRegistrationMethodEnum::NormalizedVGC })
  {
    const std::string name = "X-ray " + XRayRegistrationMethodToString(method) + " biplanar";
    runStage(name, [&]() {
      XRayRegistrationOptions o;
      o.NumberOfThreads = options.NumberOfWorkUnits;
      const auto r =
        RegisterXRay(ct, evalCase.Labels, 0, xrays, views, method, XRayOptimizerEnum::BestNeighbor, start, o);
      const double tre = meanTRE(r.Transform, {});
      regRows.push_back({ name,
                          FormatNumber(startTRE, 2),
                          FormatNumber(tre, 2),
                          std::to_string(r.Evaluations),
                          FormatNumber(r.Seconds, 1) });
      if (method == XRayRegistrationMethodEnum::VGC)
      {
        // Overlay of DRR edges before (red) and after (green) on the AP X-ray.
        auto before = RenderDRR(ct, views[0], start, DRROptions());
        auto after = RenderDRR(ct, views[0], r.Transform, DRROptions());
        auto overlay = ToRGB(xrays[0], 1, 99.5);
        OverlayEdges(overlay, GradientMagnitude(before), 0.25, 230, 40, 40);
        OverlayEdges(overlay, GradientMagnitude(after), 0.25, 40, 220, 60);
        WritePNG(overlay, out + "/registration_xray_ap.png");
        WriteTransformAtomic(r.Transform, out + "/xray_vgc.tfm");
      }
      return "TRE " + FormatNumber(startTRE, 1) + " -> " + FormatNumber(tre, 2) + " mm, " +
             std::to_string(r.Evaluations) + " evaluations";
    });
  }
  if (std::ifstream(caseDir + "/us.json"))
  {
    runStage("ultrasound rigid (LC2)", [&]() {
      auto           us = ReadImage<UltrasoundImageType>(caseDir + "/us.nii.gz", "ultrasound");
      std::ifstream  in(caseDir + "/us.json");
      nlohmann::json j;
      in >> j;
      itk::Vector<double, 3> beam;
      for (unsigned k = 0; k < 3; ++k)
      {
        beam[k] = j.at("beam_direction").at(k).get<double>();
      }
      UltrasoundRigidRegistrationOptions o;
      o.MaximumNumberOfThreads = options.NumberOfWorkUnits;
      const auto   r = RegisterUltrasoundRigid(ct, us, beam, evalCase.Labels, start, o);
      const double tre = meanTRE(r.Transform, {});
      regRows.push_back({ "ultrasound rigid (LC2)",
                          FormatNumber(startTRE, 2),
                          FormatNumber(tre, 2),
                          std::to_string(r.Evaluations),
                          FormatNumber(r.Seconds, 1) });
      return "TRE " + FormatNumber(startTRE, 1) + " -> " + FormatNumber(tre, 2) + " mm, -LC2 " +
             FormatNumber(r.MetricInitial, 3) + " -> " + FormatNumber(r.MetricFinal, 3);
    });
  }
  {
    const int         level = evalCase.Info[evalCase.Info.size() / 2].Label;
    const std::string name = "Gaussian route " + VertebraName(level);
    runStage(name, [&]() {
      const auto   r = RegisterGaussian(ct, evalCase.Labels, level, xrays, views, start, GaussianRegistrationOptions());
      const double before = meanTRE(start, { level });
      const double tre = meanTRE(r.Transform, { level });
      regRows.push_back({ name,
                          FormatNumber(before, 2),
                          FormatNumber(tre, 2),
                          std::to_string(r.Evaluations),
                          FormatNumber(r.Seconds, 1) });
      return "TRE " + FormatNumber(before, 1) + " -> " + FormatNumber(tre, 2) + " mm, " +
             std::to_string(r.NumberOfGaussians) + " Gaussians";
    });
  }
  report.Table({ "method", "start TRE (mm)", "final TRE (mm)", "evaluations", "time (s)" }, regRows);
  if (std::ifstream(out + "/registration_xray_ap.png"))
  {
    report.Figure({ "registration_xray_ap.png" },
                  { "AP X-ray with DRR edges at the start (red) and after biplanar VGC registration (green)" });
  }

  report.Section("Summary");
  std::vector<std::vector<std::string>> rows;
  for (const auto & r : summary)
  {
    rows.push_back({ r.Stage, r.Result, r.Time });
  }
  report.Table({ "stage", "result", "time" }, rows);
  report.Write(out + "/report.html");

  std::cout << "\nSummary\n";
  for (const auto & r : summary)
  {
    std::cout << "  " << std::left << std::setw(34) << r.Stage << std::setw(56) << r.Result << r.Time << "\n";
  }
  std::cout << "\nspinereg demo: report written to " << out << "/report.html" << std::endl;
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
