/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
// spinereg demo: generates the built-in phantom and runs every method that the
// build has on it, printing a progress line per stage and a summary table, and
// writing DIR/report.html with pictures.
#include "spineregDemo.h"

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
namespace demo
{
namespace
{
// VRT renders a DRR (every ray through the attenuation volume) per
// evaluation: the demo samples its rays every 2 mm instead of every CT voxel
// (StepLengthMM; the registration tests and evaluation use the default).
constexpr double kDemoVRTStepMM = 2.0;
// The groupwise rows' change of curvature (spinereg phantom --curve-change)
// when the demo's case has none: the middle of the 15-25 deg of
// flexion-extension over L1-L5 between a supine CT and a prone operation.
constexpr double kDemoCurveChangeDegrees = 20.0;

/** Per-vertebra TREs as "a / b / c" (mm, two decimals). */
std::string
joinTREs(const std::vector<double> & tres)
{
  std::string out;
  for (const double t : tres)
  {
    out += (out.empty() ? "" : " / ") + FormatNumber(t, 2);
  }
  return out;
}
} // namespace

DemoRun::DemoRun(const Arguments & a, const std::string & out, const std::string & shown)
  : m_Arguments(a)
  , m_Out(out)
  , m_Shown(shown)
  , m_CaseDir(out + "/case")
  , m_Report("SpineReg demo on the built-in lumbar-spine phantom")
  , m_Progress(ProgressPrinter::New())
{}

std::vector<std::string>
DemoRun::Run()
{
  WritePhantom();
  CompareDRRs();
  PrepareRegistrations();
  RegisterXRays();
  RegisterUltrasound();
  RegisterGaussianRoute();
  ReportRegistrations();
  ReportPerVertebraErrors();
  ReportConvergence();
  ReportUltrasoundSlices();
  ReportReconstruction();
  ReportSurfaces();
  ReportSummary();
  return m_Failed;
}

double
DemoRun::MeanTRE(const RigidTransformType * t, const std::vector<int> & levels) const
{
  const auto v = VertebraTREs(m_Case, t, levels);
  double     m = 0;
  for (double e : v)
  {
    m += e / v.size();
  }
  return m;
}

void
DemoRun::RunStage(const std::string & name, const std::function<std::string()> & body)
{
  m_Progress->SetStage("demo", name);
  const auto t = std::chrono::steady_clock::now();
  try
  {
    const std::string result = body();
    m_Progress->Report(1.0);
    m_Progress->Done();
    m_Summary.push_back({ name, result, FormatNumber(seconds(t), 1) + " s" });
  }
  catch (const std::exception & e)
  {
    m_Progress->Done("failed");
    m_Failed.push_back(name);
    std::string why = e.what();
    if (const auto * ie = dynamic_cast<const itk::ExceptionObject *>(&e))
    {
      why = ie->GetDescription();
    }
    std::replace(why.begin(), why.end(), '\n', ' ');
    m_Summary.push_back({ name, "failed: " + why.substr(0, 120), FormatNumber(seconds(t), 1) + " s" });
    m_RegistrationRows.push_back(
      { name, FormatNumber(m_StartTRE, 2), "failed", "-", "-", FormatNumber(seconds(t), 1) });
  }
}

void
DemoRun::AddConvergence(const std::string &                                        name,
                        const std::vector<std::pair<itk::SizeValueType, double>> & history,
                        const std::vector<size_t> &                                starts,
                        const std::string &                                        measure,
                        double                                                     final)
{
  MethodConvergence c{ name, {}, starts, measure, final };
  for (const auto & h : history)
  {
    c.Points.emplace_back(static_cast<double>(h.first), h.second);
  }
  m_Convergence.push_back(c);
}

void
DemoRun::WritePhantom()
{
  // 1. The phantom case: CT, labels, biplanar X-rays (independent simulator), truth.
  m_Options = PhantomOptionsFromArguments(m_Arguments);
  std::string stage;
  m_Options.Progress = [&](const std::string & s, double f) {
    if (s != stage)
    {
      stage = s;
      m_Progress->SetStage("demo", "phantom: " + s);
    }
    m_Progress->Report(f);
  };
  auto t0 = std::chrono::steady_clock::now();
  WritePhantomCase(m_CaseDir, m_Options);
  m_Progress->Done();
  m_Progress->SetStage("demo", "phantom: ultrasound");
  {
    UltrasoundCaseOptions us;
    us.NumberOfWorkUnits = m_Options.NumberOfWorkUnits;
    WriteUltrasoundCase(m_CaseDir, m_Options, us);
  }
  m_Options.Progress = nullptr; // it refers to this stage's locals
  m_Progress->Report(1.0);
  m_Progress->Done();
  m_Summary.push_back({ "phantom (" + m_Options.Preset + ", " + m_Options.Levels + ")",
                        "case written to " + m_Shown + "/case",
                        FormatNumber(seconds(t0), 1) + " s" });
  PrintStatus("demo", "phantom written to " + m_Shown + "/case");

  m_CT = ReadImage<CTImageType>(m_CaseDir + "/ct.nii.gz", "CT");
  m_Truth = ReadCaseTruth(m_CaseDir + "/truth.json");
  const auto size = m_CT->GetLargestPossibleRegion().GetSize();
  m_Report.Section("Phantom",
                   "Synthetic lumbar spine " + m_Options.Levels + ", CT " + std::to_string(size[0]) + "x" +
                     std::to_string(size[1]) + "x" + std::to_string(size[2]) + " voxels; X-rays simulated with a " +
                     "polychromatic spectrum, scatter, Poisson noise and detector blur from the analytic anatomy " +
                     "(not from the CT voxels and not with the DRR model).");
}

void
DemoRun::CompareDRRs()
{
  // 2. DRRs at the true pose and at the identity (the uncorrected start).
  m_Report.Section("DRR against the simulated X-rays",
                   "Red: edges of the DRR at the identity pose (where registration starts); green: at the true "
                   "pose. The DRR model (monochromatic line integrals of the CT) differs from the acquisition; "
                   "their correlation at the true pose shows how well it explains the X-ray.");
  std::vector<std::vector<std::string>> drrRows;
  for (const std::string view : { "ap", "lat" })
  {
    m_Progress->SetStage("demo", "DRR " + view);
    const auto geometry = ReadView(m_CaseDir + "/view_" + view + ".json");
    auto       xray = ReadImage<ProjectionImageType>(m_CaseDir + "/xray_" + view + ".mha", "X-ray");
    geometry.CheckImageMatches(xray, "X-ray " + view);
    DRROptions drrOptions;
    drrOptions.NumberOfThreads = static_cast<unsigned>(m_Options.NumberOfWorkUnits);
    const auto   t0 = std::chrono::steady_clock::now();
    auto         atTruth = RenderDRR(m_CT, geometry, m_Truth.Global, drrOptions);
    const double drrSeconds = seconds(t0);
    auto         atIdentity = RenderDRR(m_CT, geometry, nullptr, drrOptions);
    m_Progress->Report(1.0);
    m_Progress->Done();
    WriteImageAtomic(atTruth.GetPointer(), m_Out + "/drr_" + view + "_truth.mha");
    const double c1 = ncc(atTruth, xray), c0 = ncc(atIdentity, xray);
    const double g1 = gradientCorrelation(atTruth, xray), g0 = gradientCorrelation(atIdentity, xray);
    drrRows.push_back({ view,
                        std::to_string(geometry.GetSize()[0]) + "x" + std::to_string(geometry.GetSize()[1]),
                        FormatNumber(drrSeconds * 1000.0, 0),
                        FormatNumber(c0, 4),
                        FormatNumber(c1, 4),
                        FormatNumber(g0, 4),
                        FormatNumber(g1, 4) });
    m_Summary.push_back({ "DRR " + view,
                          "GC with X-ray: identity " + FormatNumber(g0, 3) + ", truth " + FormatNumber(g1, 3),
                          FormatNumber(drrSeconds * 1000.0, 0) + " ms" });

    auto xrayRGB = ToRGB(xray, 1, 99.5);
    WritePNG(xrayRGB, m_Out + "/xray_" + view + ".png");
    WritePNG(ToRGB(atTruth, 1, 99.5), m_Out + "/drr_" + view + "_truth.png");
    auto overlay = ToRGB(xray, 1, 99.5);
    OverlayEdges(overlay, GradientMagnitude(atIdentity), 0.25, 230, 40, 40);
    OverlayEdges(overlay, GradientMagnitude(atTruth), 0.25, 40, 220, 60);
    WritePNG(overlay, m_Out + "/overlay_" + view + ".png");
    m_Report.Figure(
      { "xray_" + view + ".png", "drr_" + view + "_truth.png", "overlay_" + view + ".png" },
      { "simulated X-ray (" + view + ")", "DRR at the true pose", "DRR edges: identity (red), truth (green)" });
  }
  m_Report.Table(
    { "view", "detector", "DRR time (ms)", "NCC at identity", "NCC at truth", "GC at identity", "GC at truth" },
    drrRows);
}

void
DemoRun::PrepareRegistrations()
{
  // 3. Registrations from one displaced start (the truth seen through a random
  //    +-8 mm / +-6 deg offset, seeded), each method reporting its TRE.
  m_Case = LoadEvaluationCase(m_CaseDir);
  for (const std::string v : { "ap", "lat" })
  {
    m_Views.push_back(ReadView(m_CaseDir + "/view_" + v + ".json"));
    m_XRays.push_back(ReadImage<ProjectionImageType>(m_CaseDir + "/xray_" + v + ".mha", "X-ray").GetPointer());
  }
  m_WorldCentre = InvertRigid(m_Truth.Global)->TransformPoint(RegionCentre(m_Case, {}));
  RandomStartGenerator starts(m_Options.Seed + 101, 8.0, 6.0);
  m_Start = starts.NextStart(m_Truth.Global, m_WorldCentre);
  m_StartTRE = MeanTRE(m_Start, {});
  // Per-vertebra TRE of every method (bars), in evalCase.Info order.
  m_TRESeries = { "start" };
  m_TREValues = { VertebraTREs(m_Case, m_Start, {}) };
  m_Report.Section("Registration",
                   "Every method starts from the same displaced pose (mean TRE " + FormatNumber(m_StartTRE, 1) +
                     " mm over the vertebrae); TRE is the RMS error over the 8 bounding-box corners of each vertebra, "
                     "against the phantom's ground truth.");
}

void
DemoRun::RegisterXRays()
{
  // 3a. X-ray: the CT side (gradient volume, and the attenuation image for
  //     VRT) prepared once for every X-ray method, then each method from the
  //     same start; biplanar, and VGC on the AP view alone, which sees only the
  //     in-plane part of the error (its TRE includes the unobservable depth).
  m_XRayOptions.NumberOfThreads = m_Options.NumberOfWorkUnits;
  RunStage("X-ray CT preparation", [&]() {
    m_XRayCT = PrepareXRayCT(m_CT, m_Case.Labels, 0, m_XRayOptions, true);
    return std::to_string(m_XRayCT.Volume->Voxels.size()) + " significant voxels (gradient volume for every method)";
  });
  {
    const auto inverse = InvertRigid(m_Truth.Global);
    for (const auto & info : m_Case.Info)
    {
      for (const auto & corner : info.Corners)
      {
        m_XRayTargets.push_back(inverse->TransformPoint(corner));
      }
    }
  }
  struct XRayRun
  {
    XRayRegistrationMethodEnum Method;
    std::vector<size_t>        Views; // into views / xrays
    std::string                Label;
  };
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
    RunStage(name, [&]() {
      if (!m_XRayCT.Volume)
      {
        throw std::runtime_error("no prepared CT (the X-ray CT preparation failed)");
      }
      XRayRegistrationOptions o = m_XRayOptions;
      if (run.Method == XRayRegistrationMethodEnum::VRT)
      {
        o.StepLengthMM = kDemoVRTStepMM;
      }
      std::vector<ProjectionImageType::ConstPointer> runXRays;
      std::vector<itk::XRayViewGeometry>             runViews;
      for (size_t v : run.Views)
      {
        runXRays.push_back(m_XRays[v]);
        runViews.push_back(m_Views[v]);
      }
      const auto r =
        RegisterXRay(m_XRayCT, runXRays, runViews, run.Method, XRayOptimizerEnum::BestNeighbor, m_Start, o);
      const double tre = MeanTRE(r.Transform, {});
      double       inPlane = 0.0;
      for (const auto & view : runViews)
      {
        inPlane +=
          ComputeInPlaneTargetRegistrationError(r.Transform, m_Truth.Global, m_XRayTargets, view) / runViews.size();
      }
      m_TRESeries.push_back(upper + " " + run.Label);
      m_TREValues.push_back(VertebraTREs(m_Case, r.Transform, {}));
      m_RegistrationRows.push_back({ name,
                                     FormatNumber(m_StartTRE, 2),
                                     FormatNumber(tre, 2),
                                     FormatNumber(inPlane, 2),
                                     std::to_string(r.Evaluations),
                                     FormatNumber(r.Seconds, 1) });
      AddConvergence(name,
                     r.History,
                     std::vector<size_t>(r.HistoryStageStarts.begin(), r.HistoryStageStarts.end()),
                     run.Method == XRayRegistrationMethodEnum::VGC ? "-VGC" : "-gradient correlation",
                     r.MetricFinal);
      if (run.Method == XRayRegistrationMethodEnum::VGC && run.Views.size() == 2)
      {
        // Overlay of DRR edges before (red) and after (green) on the AP X-ray.
        auto before = RenderDRR(m_CT, m_Views[0], m_Start, DRROptions());
        auto after = RenderDRR(m_CT, m_Views[0], r.Transform, DRROptions());
        auto overlay = ToRGB(m_XRays[0], 1, 99.5);
        OverlayEdges(overlay, GradientMagnitude(before), 0.25, 230, 40, 40);
        OverlayEdges(overlay, GradientMagnitude(after), 0.25, 40, 220, 60);
        WritePNG(overlay, m_Out + "/registration_xray_ap.png");
        WriteTransformAtomic(r.Transform, m_Out + "/xray_vgc.tfm");
        m_VGCResult = r.Transform;
      }
      if (run.Views.size() == 1 && m_Views.size() > 1)
      {
        // The AP-only result seen on the lateral X-ray, which it did not use:
        // its depth error (along the AP rays) shows there.
        auto after = RenderDRR(m_CT, m_Views[1], r.Transform, DRROptions());
        auto truthDRR = RenderDRR(m_CT, m_Views[1], m_Truth.Global, DRROptions());
        auto overlay = ToRGB(m_XRays[1], 1, 99.5);
        OverlayEdges(overlay, GradientMagnitude(truthDRR), 0.25, 60, 120, 255);
        OverlayEdges(overlay, GradientMagnitude(after), 0.25, 40, 220, 60);
        WritePNG(overlay, m_Out + "/registration_xray_lat_aponly.png");
      }
      return "TRE " + FormatNumber(m_StartTRE, 1) + " -> " + FormatNumber(tre, 2) + " mm (in-plane " +
             FormatNumber(inPlane, 2) + "), " + std::to_string(r.Evaluations) + " evaluations";
    });
  }
}

void
DemoRun::RegisterUltrasound()
{
  // 3b. Ultrasound: rigid LC2, then groupwise (one rigid block per vertebra)
  //     from the rigid result, without the spine model (sigma = 0) and with it.
  if (std::ifstream(m_CaseDir + "/us.json"))
  {
    RunStage("ultrasound rigid (LC2)", [&]() {
      auto                               us = ReadImage<UltrasoundImageType>(m_CaseDir + "/us.nii.gz", "ultrasound");
      const auto                         beam = ReadCaseBeamDirection(m_CaseDir);
      UltrasoundRigidRegistrationOptions o;
      o.MaximumNumberOfThreads = m_Options.NumberOfWorkUnits;
      const auto   r = RegisterUltrasoundRigid(m_CT, us, beam, m_Case.Labels, m_Start, o);
      const double tre = MeanTRE(r.Transform, {});
      m_Ultrasound = us;
      m_UltrasoundBeam = beam;
      m_UltrasoundResult = r.Transform;
      m_TRESeries.push_back("LC2 rigid (US)");
      m_TREValues.push_back(VertebraTREs(m_Case, r.Transform, {}));
      m_RegistrationRows.push_back({ "ultrasound rigid (LC2)",
                                     FormatNumber(m_StartTRE, 2),
                                     FormatNumber(tre, 2),
                                     "-",
                                     std::to_string(r.Evaluations),
                                     FormatNumber(r.Seconds, 1) });
      AddConvergence("ultrasound rigid (LC2)", r.History, r.HistoryLevelStarts, "-LC2", r.MetricFinal);
      return "TRE " + FormatNumber(m_StartTRE, 1) + " -> " + FormatNumber(tre, 2) + " mm, -LC2 " +
             FormatNumber(r.MetricInitial, 3) + " -> " + FormatNumber(r.MetricFinal, 3);
    });
  }
  if (!m_Ultrasound || !m_UltrasoundResult)
  {
    return;
  }
  // Groupwise (one rigid block per vertebra) is for a spine whose shape
  // changed after the CT; on a spine imaged as it was scanned the rigid
  // pose is already every vertebra's. Unless the demo's own case is bent
  // (--curve-change), the groupwise rows register a second case: the same
  // phantom with the spine of its ultrasound bent by kDemoCurveChangeDegrees
  // about the joints, from its own rigid LC2 result.
  EvaluationCase               bentCase;
  UltrasoundImageType::Pointer bentUS = m_Ultrasound;
  itk::Vector<double, 3>       bentBeam = m_UltrasoundBeam;
  RigidTransformType::Pointer  bentRigid = m_UltrasoundResult;
  const bool                   ownCase = m_Options.CurveChangeDegrees != 0.0;
  const std::string            bentName =
    "spine bent " + FormatNumber(ownCase ? m_Options.CurveChangeDegrees : kDemoCurveChangeDegrees, 0) + " deg";
  if (ownCase)
  {
    bentCase = m_Case;
  }
  else
  {
    RunStage("ultrasound rigid (LC2), " + bentName, [&]() {
      const std::string  dir = m_Out + "/case_bent";
      PhantomCaseOptions o = m_Options;
      o.CurveChangeDegrees = kDemoCurveChangeDegrees;
      o.DetectorSize = 48; // its X-rays are not used
      o.DetectorSpacingMM = 6.4;
      o.MaterialSpacingMM = 4.0;
      o.Progress = nullptr;
      m_Progress->SetStage("demo", "phantom: " + bentName);
      WritePhantomCase(dir, o);
      UltrasoundCaseOptions uo;
      uo.NumberOfWorkUnits = m_Options.NumberOfWorkUnits;
      WriteUltrasoundCase(dir, o, uo);
      m_Progress->Done();
      bentCase = LoadEvaluationCase(dir);
      bentUS = ReadImage<UltrasoundImageType>(dir + "/us.nii.gz", "ultrasound");
      bentBeam = ReadCaseBeamDirection(dir);
      // The same kind of start as the other methods', about this case's truth.
      RandomStartGenerator starts(m_Options.Seed + 101, 8.0, 6.0);
      const auto           start = starts.NextStart(
        bentCase.Truth.Global, InvertRigid(bentCase.Truth.Global)->TransformPoint(RegionCentre(bentCase, {})));
      UltrasoundRigidRegistrationOptions ro;
      ro.MaximumNumberOfThreads = m_Options.NumberOfWorkUnits;
      const auto r = RegisterUltrasoundRigid(bentCase.CT, bentUS, bentBeam, bentCase.Labels, start, ro);
      bentRigid = r.Transform;
      const auto   startTREs = VertebraTREs(bentCase, start, {});
      const auto   tres = VertebraTREs(bentCase, r.Transform, {});
      const double startTRE = Mean(startTREs), tre = Mean(tres);
      m_TRESeries.push_back("LC2 rigid (US, " + bentName + ")");
      m_TREValues.push_back(tres);
      m_RegistrationRows.push_back({ "ultrasound rigid (LC2), " + bentName,
                                     FormatNumber(startTRE, 2),
                                     FormatNumber(tre, 2),
                                     "-",
                                     std::to_string(r.Evaluations),
                                     FormatNumber(r.Seconds, 1) });
      AddConvergence("ultrasound rigid (LC2), " + bentName, r.History, r.HistoryLevelStarts, "-LC2", r.MetricFinal);
      return "TRE " + FormatNumber(startTRE, 1) + " -> " + FormatNumber(tre, 2) + " mm (vertebrae " + joinTREs(tres) +
             ")";
    });
    if (!bentCase.CT)
    {
      return;
    }
  }
  const double rigidTRE = Mean(VertebraTREs(bentCase, bentRigid, {}));
  for (const double sigma : { 0.0, UltrasoundGroupwiseRegistrationOptions().Sigma })
  {
    const std::string name = "US groupwise, sigma = " + FormatNumber(sigma, 1) +
                             (sigma > 0 ? " (spine model)" : " (no model)") + ", " + bentName;
    RunStage(name, [&]() {
      UltrasoundGroupwiseRegistrationOptions o;
      o.Sigma = sigma;
      o.RigidInitialization = false; // from the LC2 rigid result above
      o.MaximumNumberOfThreads = m_Options.NumberOfWorkUnits;
      const auto          r = RegisterUltrasoundGroupwise(bentCase.CT, bentUS, bentBeam, bentCase.Labels, bentRigid, o);
      std::vector<double> perVertebra;
      for (const auto & info : bentCase.Info)
      {
        const int b = r.Vertebrae->GetBlockOfLabel(info.Label);
        perVertebra.push_back(
          VertebraTREs(bentCase, r.Vertebrae->GetTransform(static_cast<unsigned>(b)), { info.Label }).at(0));
      }
      const double tre = Mean(perVertebra);
      m_TRESeries.push_back("groupwise sigma " + FormatNumber(sigma, 1) + " (US, " + bentName + ")");
      m_TREValues.push_back(perVertebra);
      m_RegistrationRows.push_back({ name + ", from its LC2 result",
                                     FormatNumber(rigidTRE, 2),
                                     FormatNumber(tre, 2),
                                     "-",
                                     std::to_string(r.Evaluations),
                                     FormatNumber(r.GroupwiseSeconds, 1) });
      AddConvergence("groupwise sigma = " + FormatNumber(sigma, 1), r.History, {}, "-LC2 + sigma E", r.MetricFinal);
      const std::string dir = m_Out + "/groupwise_sigma_" + FormatNumber(sigma, 1);
      MakeDirectories(dir);
      r.Vertebrae->WriteTransforms(dir);
      return "TRE " + FormatNumber(rigidTRE, 2) + " -> " + FormatNumber(tre, 2) + " mm (vertebrae " +
             joinTREs(perVertebra) + "), LC2 " + FormatNumber(r.LC2Initial, 3) + " -> " + FormatNumber(r.LC2Final, 3) +
             ", E " + FormatNumber(r.EnergyFinal, 3);
    });
  }
}

void
DemoRun::RegisterGaussianRoute()
{
  // 3c. The Gaussian route on the middle vertebra.
  {
    const int         level = m_Case.Info[m_Case.Info.size() / 2].Label;
    const std::string name = "Gaussian route " + VertebraName(level);
    RunStage(name, [&]() {
      const auto r =
        RegisterGaussian(m_CT, m_Case.Labels, level, m_XRays, m_Views, m_Start, GaussianRegistrationOptions());
      const double before = MeanTRE(m_Start, { level });
      const double tre = MeanTRE(r.Transform, { level });
      m_Gaussian = r;
      m_GaussianLevel = level;
      auto perVertebra = VertebraTREs(m_Case, r.Transform, {});
      for (size_t k = 0; k < perVertebra.size(); ++k)
      {
        if (m_Case.Info[k].Label != level)
        {
          perVertebra[k] = std::nan("");
        }
      }
      m_TRESeries.push_back("Gaussian route (" + VertebraName(level) + " only)");
      AddConvergence(name + ": reconstruction",
                     r.ReconstructionHistory,
                     r.ReconstructionHistoryLevelStarts,
                     "reconstruction loss",
                     r.ReconstructionHistory.empty() ? 0.0 : r.ReconstructionHistory.back().second);
      AddConvergence(name + ": 3D/3D", r.History, r.HistoryLevelStarts, "3D/3D metric", r.MetricFinal);
      m_TREValues.push_back(perVertebra);
      m_RegistrationRows.push_back({ name,
                                     FormatNumber(before, 2),
                                     FormatNumber(tre, 2),
                                     "-",
                                     std::to_string(r.Evaluations),
                                     FormatNumber(r.Seconds, 1) });
      return "TRE " + FormatNumber(before, 1) + " -> " + FormatNumber(tre, 2) + " mm, " +
             std::to_string(r.NumberOfGaussians) + " Gaussians";
    });
  }
}

void
DemoRun::ReportRegistrations()
{
  m_Report.Table({ "method", "start TRE (mm)", "final TRE (mm)", "in-plane TRE (mm)", "evaluations", "time (s)" },
                 m_RegistrationRows);
  m_Report.Paragraph("In-plane TRE: the part of the error perpendicular to each X-ray's rays (mean over the views "
                     "used), what a view can observe; with the AP view alone the depth along its rays is "
                     "unconstrained. VRT samples its rays every " +
                     FormatNumber(kDemoVRTStepMM, 1) +
                     " mm in the demo (the default is the CT's voxel size). The groupwise rows register "
                     "the phantom with the spine of its ultrasound bent about the joints after the CT (--curve-change; "
                     "on a spine imaged as scanned the rigid pose is every vertebra's already), from that case's "
                     "LC2 rigid result (their start TRE is its TRE); their time excludes it, and their TRE is each "
                     "vertebra's own transform's.");
  {
    std::vector<std::string> images, captions;
    if (std::ifstream(m_Out + "/registration_xray_ap.png"))
    {
      images.push_back("registration_xray_ap.png");
      captions.push_back("AP X-ray with DRR edges at the start (red) and after biplanar VGC registration (green)");
    }
    if (std::ifstream(m_Out + "/registration_xray_lat_aponly.png"))
    {
      images.push_back("registration_xray_lat_aponly.png");
      captions.push_back("lateral X-ray with DRR edges at the truth (blue) and after VGC on the AP view alone "
                         "(green): the AP view does not see the depth error");
    }
    if (!images.empty())
    {
      m_Report.Figure(images, captions);
    }
  }
}

} // namespace demo

namespace
{
using namespace itk::spinereg;

int
runDemo(const Arguments & a)
{
  const std::string        out = a.Get("out", "demo-output");
  std::vector<std::string> failed;
  // Everything goes to a temporary folder renamed at the end: a demo that
  // stops half-way leaves no half-written folder.
  WriteDirectoryAtomic(out, [&](const std::string & folder) { failed = demo::DemoRun(a, folder, out).Run(); });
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
