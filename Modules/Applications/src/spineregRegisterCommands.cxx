/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
// spinereg register-xray, register-us, register-gaussian: thin layers over the
// library's registration functions (VolumeGradient, Ultrasound,
// RadiativeGaussians), with the argument checks and outputs of docs/cli.md.
#include "spineregArguments.h"
#include "spineregGroupwise.h"

#include "itkRadiativeGaussianRegistration.h"
#include "itkSpineRegIO.h"
#include "itkSpineRegLabelUtilities.h"
#include "itkSpineRegMPIContext.h"
#include "itkSpineRegRigidPose.h"
#include "itkSpineRegUltrasoundRegistration.h"
#include "itkSpineRegXRayRegistration.h"
#include "itkMultiThreaderBase.h"

#include <cmath>
#include <iomanip>
#include <sstream>

namespace spinereg
{
namespace
{
using namespace itk::spinereg;

int
parseLevel(const std::string & text)
{
  const int byName = VertebraLabelFromName(text);
  if (byName > 0)
  {
    return byName;
  }
  size_t used = 0;
  int    v = -1;
  try
  {
    v = std::stoi(text, &used);
  }
  catch (...)
  {
    used = 0;
  }
  if (used == 0 || used != text.size() || v <= 0 || v > 255)
  {
    throw UsageError("--level must be a vertebra name such as L3 or a label value in [1, 255], not \"" + text + "\"");
  }
  return v;
}

struct CTInputs
{
  CTImageType::Pointer        CT;
  LabelImageType::Pointer     Labels;
  int                         Level{ 0 };
  RigidTransformType::Pointer Init;
};

CTInputs
readCTInputs(const Arguments & a, bool labelsRequired)
{
  CTInputs in;
  in.CT = ReadCTArgument(a);
  if (a.Has("labels"))
  {
    in.Labels = ReadImage<LabelImageType>(a.Get("labels"), "label map");
    CheckLabelMapMatches(in.CT, in.Labels);
  }
  else if (labelsRequired)
  {
    throw UsageError("--labels is required");
  }
  if (a.Has("level"))
  {
    if (!in.Labels)
    {
      throw UsageError("--level needs --labels");
    }
    in.Level = parseLevel(a.Get("level"));
    // A name such as L3 in a map that numbers the lumbar vertebrae 1..5.
    const int inMap = VertebraLabelFromName(a.Get("level"), ComputeLabelInfo(in.Labels));
    in.Level = inMap > 0 ? inMap : in.Level;
    GetLabelInfo(in.Labels, in.Level); // throws if the label is absent
  }
  if (a.Has("init"))
  {
    in.Init = ReadRigidTransform(a.Get("init"));
  }
  return in;
}

void
readViews(const Arguments &                                a,
          std::vector<ProjectionImageType::ConstPointer> & xrays,
          std::vector<itk::XRayViewGeometry> &             views)
{
  const auto xs = a.GetAll("xray");
  const auto vs = a.GetAll("view");
  if (xs.size() != vs.size())
  {
    throw UsageError("give one --view per --xray (got " + std::to_string(xs.size()) + " X-rays and " +
                     std::to_string(vs.size()) + " views)");
  }
  for (size_t k = 0; k < xs.size(); ++k)
  {
    auto view = ReadView(vs[k]);
    auto xray = ReadImage<ProjectionImageType>(xs[k], "X-ray");
    CheckImageIsUsable(xray.GetPointer(), "X-ray \"" + xs[k] + "\"");
    view.CheckImageMatches(xray, "X-ray \"" + xs[k] + "\"");
    xrays.push_back(xray.GetPointer());
    views.push_back(view);
  }
}

int
runRegisterXRay(const Arguments & a)
{
  // Under `mpirun -np K spinereg register-xray ...` every rank reads the same
  // inputs and builds the same metrics; rank 0 optimises and writes the
  // outputs, the others evaluate their share of each population (best-neighbor
  // and cmaes). Launched without mpirun this is a one-process context.
  MPIContext mpi(nullptr, nullptr);
  CheckOutputLocations(a, { "out", "report" });
  const auto                                     in = readCTInputs(a, false);
  std::vector<ProjectionImageType::ConstPointer> xrays;
  std::vector<itk::XRayViewGeometry>             views;
  readViews(a, xrays, views);
  const auto        method = XRayRegistrationMethodFromString(a.Get("method"));
  const auto        optimizerName = a.Get("optimizer", "best-neighbor");
  XRayOptimizerEnum optimizer;
  try
  {
    optimizer = XRayOptimizerFromString(optimizerName);
  }
  catch (const itk::ExceptionObject &)
  {
    throw UsageError("--optimizer must be best-neighbor, cmaes or powell for register-xray, not \"" + optimizerName +
                     "\"");
  }
  XRayRegistrationOptions options;
  options.NumberOfThreads = ParseThreads(a);
  if (a.Has("max-evaluations"))
  {
    const long n = a.GetInt("max-evaluations", 0);
    if (n < 1)
    {
      throw UsageError("--max-evaluations must be >= 1");
    }
    options.MaximumEvaluations = static_cast<unsigned>(n);
  }
  const long seed = a.GetInt("seed", 1);
  if (seed < 0 || seed > 0x7fffffffL)
  {
    throw UsageError("--seed must be in [0, 2147483647]");
  }
  options.Seed = static_cast<unsigned>(seed);
  options.CheckNeighbouringLevels = a.Has("level-check");
  options.HoldDepthWithOneView = !a.Has("free-depth");
  options.MaximumCTSpacingMM = a.GetDoubleInRange("max-ct-spacing", options.MaximumCTSpacingMM, 0.0, 100.0);
  options.MPI = &mpi;
  options.Progress = TerminalProgress("register-xray");
  const auto prepared = PrepareXRayCT(in.CT,
                                      in.Labels,
                                      in.Level,
                                      options,
                                      method == XRayRegistrationMethodEnum::VRT,
                                      method == XRayRegistrationMethodEnum::VGR);
  if (!mpi.IsMaster())
  {
    return ServeXRayRegistration(prepared, xrays, views, method, in.Init, options);
  }
  auto result = RegisterXRay(prepared, xrays, views, method, optimizer, in.Init, options);
  result.PreprocessingSeconds = prepared.Seconds;
  result.Seconds += prepared.Seconds;
  std::vector<OutputWriter> outputs;
  if (a.Has("report"))
  {
    outputs.emplace_back(a.Get("report"), [&](const std::string & f) {
      WriteTextFileAtomic(f, XRayRegistrationResultToJSON(result, method));
    });
  }
  outputs.emplace_back(a.Get("out"), [&](const std::string & f) { WriteTransformAtomic(result.Transform, f); });
  WriteOutputsOrNone(outputs);
  PrintStatus("register-xray",
              "wrote " + a.Get("out") + " (" + XRayRegistrationMethodToString(method) + ", " +
                XRayOptimizerToString(optimizer) + ", metric " + std::to_string(result.MetricInitial) + " -> " +
                std::to_string(result.MetricFinal) + ", " + std::to_string(result.Evaluations) + " evaluations, " +
                std::to_string(result.Seconds).substr(0, 5) + " s" +
                (mpi.GetSize() > 1 ? ", " + std::to_string(mpi.GetSize()) + " MPI ranks" : std::string()) + ")");
  if (result.LevelShift != 0)
  {
    PrintStatus("register-xray",
                std::string("the wrong-level check moved the result to the ") +
                  (result.LevelShift > 0 ? "next" : "previous") + " label's position (a better value there)");
  }
  if (result.DepthWeaklyDetermined)
  {
    std::ostringstream d;
    d << std::fixed << std::setprecision(2) << "(" << result.DepthDirection[0] << ", " << result.DepthDirection[1]
      << ", " << result.DepthDirection[2] << ")";
    PrintStatus("register-xray",
                "note: the depth (the translation along the view's rays, world direction " + d.str() +
                  ") is weakly determined by " + (views.size() == 1 ? "one view" : "views less than 30 deg apart") +
                  "; trust the in-plane pose, add a second view for 3D");
  }
  return 0;
}

int
runRegisterUS(const Arguments & a)
{
  const std::string mode = a.Get("mode");
  if (mode != "rigid" && mode != "groupwise")
  {
    throw UsageError("--mode must be rigid or groupwise");
  }
  if (mode == "groupwise")
  {
    return RunRegisterUSGroupwise(a);
  }
  if (a.Has("sigma"))
  {
    throw UsageError("--sigma applies to --mode groupwise only");
  }
  a.RejectOptionsFor("groupwise", "--mode groupwise");
  CheckOutputLocations(a, { "out", "report" });
  const auto in = readCTInputs(a, false);
  auto       us = ReadImage<UltrasoundImageType>(a.Get("us"), "ultrasound");
  CheckImageIsUsable(us.GetPointer(), "ultrasound \"" + a.Get("us") + "\"");
  const auto                         beam = ParseBeamDirection(a);
  UltrasoundRigidRegistrationOptions options;
  options.MaximumNumberOfThreads = ParseThreads(a);
  options.Seed = static_cast<unsigned>(a.GetInt("seed", 1));
  options.CheckNeighbouringLevels = !a.Has("no-level-check");
  options.Optimizer = ParseUltrasoundRigidOptimizer(a);
  ParseUltrasoundRigidMeasures(a, options);
  options.Progress = TerminalProgress("register-us");
  const auto                result = RegisterUltrasoundRigid(in.CT, us, beam, in.Labels, in.Init, options);
  RegistrationReport        r;
  std::vector<OutputWriter> outputs;
  if (a.Has("report"))
  {
    r.MetricInitial = result.MetricInitial;
    r.MetricFinal = result.MetricFinal;
    r.Evaluations = static_cast<long>(result.Evaluations);
    r.Seconds = result.Seconds;
    r.Converged = result.Converged;
    r.StopReason = result.StopReason;
    r.History = result.History;
    r.HistoryStageStarts = result.HistoryLevelStarts;
    r.ExtraText["mode"] = mode;
    r.ExtraText["metric"] = "-LC2";
    outputs.emplace_back(a.Get("report"), [&](const std::string & f) { WriteReportJSON(f, r); });
  }
  outputs.emplace_back(a.Get("out"), [&](const std::string & f) { WriteTransformAtomic(result.Transform, f); });
  WriteOutputsOrNone(outputs);
  PrintStatus("register-us",
              "wrote " + a.Get("out") + " (-LC2 " + std::to_string(result.MetricInitial) + " -> " +
                std::to_string(result.MetricFinal) + ", " + std::to_string(result.Evaluations) + " evaluations)");
  return 0;
}

int
runRegisterGaussian(const Arguments & a)
{
  CheckOutputLocations(a, { "out", "report", "reconstruction" });
  const auto in = readCTInputs(a, true);
  if (!a.Has("level"))
  {
    throw UsageError("--level is required");
  }
  std::vector<ProjectionImageType::ConstPointer> xrays;
  std::vector<itk::XRayViewGeometry>             views;
  readViews(a, xrays, views);
  if (xrays.size() != 2)
  {
    throw UsageError("register-gaussian needs exactly two views (AP and lateral)");
  }
  const unsigned threads = ParseThreads(a);
  if (threads > 0)
  {
    // The route's projectors, voxelizers and v4 metric take ITK's default thread count.
    itk::MultiThreaderBase::SetGlobalDefaultNumberOfThreads(threads);
  }
  GaussianRegistrationOptions options;
  options.Reconstruction.PoseMeasure = ParsePoseMeasure(a);
  options.MaximumCTSpacingMM = a.GetDoubleInRange("max-ct-spacing", options.MaximumCTSpacingMM, 0.0, 100.0);
  options.Progress = TerminalProgress("register-gaussian");
  // The preoperative part (prior fit, 3D/3D target) once per CT vertebra: --prior caches the fit.
  const auto prep = PrepareGaussianVertebra(in.CT, in.Labels, in.Level, options, a.Get("prior", ""));
  options.Prior = prep.Prior;
  options.Target = prep.Target.GetPointer();
  auto result = RegisterGaussian(in.CT, in.Labels, in.Level, xrays, views, in.Init, options);
  result.PriorSeconds = prep.Seconds;
  result.PriorPSNR = prep.PriorPSNR;
  result.PriorSSIM = prep.PriorSSIM;
  std::vector<OutputWriter> outputs;
  if (a.Has("reconstruction"))
  {
    outputs.emplace_back(a.Get("reconstruction"),
                         [&](const std::string & f) { WriteImageAtomic(result.Reconstruction.GetPointer(), f); });
  }
  RegistrationReport r;
  if (a.Has("report"))
  {
    r.MetricInitial = result.MetricInitial;
    r.MetricFinal = result.MetricFinal;
    r.Evaluations = result.Evaluations;
    r.Seconds = result.Seconds;
    r.Converged = result.Converged;
    r.StopReason = result.StopReason;
    r.History = result.History; // the 3D/3D registration (metric_initial/final are its values)
    r.HistoryStageStarts = result.HistoryLevelStarts;
    r.Extra["reconstruction_seconds"] = result.ReconstructionSeconds;
    r.Extra["registration_seconds"] = result.RegistrationSeconds;
    r.Extra["prior_seconds"] = result.PriorSeconds;
    r.Extra["prior_psnr"] = result.PriorPSNR;
    r.Extra["prior_ssim"] = result.PriorSSIM;
    r.Extra["prior_from_file"] = prep.PriorFromFile ? 1.0 : 0.0;
    r.Extra["reconstruction_cpu_seconds"] = result.ReconstructionCPUSeconds;
    r.Extra["registration_cpu_seconds"] = result.RegistrationCPUSeconds;
    r.Extra["number_of_gaussians"] = result.NumberOfGaussians;
    r.Extra["projection_ssim"] = result.ProjectionSSIM;
    outputs.emplace_back(a.Get("report"), [&](const std::string & f) { WriteReportJSON(f, r); });
  }
  outputs.emplace_back(a.Get("out"), [&](const std::string & f) { WriteTransformAtomic(result.Transform, f); });
  WriteOutputsOrNone(outputs);
  PrintStatus("register-gaussian",
              "wrote " + a.Get("out") + " (" + std::to_string(result.NumberOfGaussians) + " Gaussians, " +
                std::to_string(result.Seconds).substr(0, 5) + " s)");
  return 0;
}

const OptionSpec kThreads{ "threads", "N", "number of threads", false, false, "0 = all cores" };
} // namespace

void
AddRegisterCommands(CommandList & commands)
{
  {
    Command c;
    c.Name = "register-xray";
    c.Synopsis = "Rigid 2D/3D registration of the CT (or one vertebra) to one or more X-ray views.";
    c.Description =
      "Methods (Wein et al. 2005): vrt (ray-cast DRR + gradient correlation, the reference), vgr\n"
      "(volume gradient rendering), vgc (gradient splatting correlation, no DRR), nvgc (normalised\n"
      "VGC). OUT maps world (X-ray) points to CT points; its centre is the registered region's centroid.\n"
      "Under mpirun -np K the populations of best-neighbor and cmaes are evaluated on all K ranks\n"
      "(same result as one process).";
    c.Options = {
      { "ct", "CT", "CT in HU (a file, or a folder of DICOM slices)", true },
      SeriesOptionSpec(),
      { "xray", "A.mha", "X-ray image (give one --view per --xray)", true, true },
      { "view", "A.json", "view geometry of the X-ray before it", true, true },
      { "labels", "L", "label map on the CT grid", false },
      { "level", "N", "register one vertebra: its label value or name (L3)", false },
      { "method", "M", "vrt, vgr, vgc or nvgc", true },
      { "optimizer", "NAME", "best-neighbor, cmaes or powell", false, false, "best-neighbor" },
      { "init", "T0", "initial world-to-CT transform", false, false, "identity" },
      { "out", "T", "output transform (.tfm, .h5)", true },
      { "report", "R.json", "write a JSON report", false },
      { "free-depth",
        "",
        "with one view: search the depth along its rays too (by default the best-neighbour search holds the start's "
        "depth, which one view barely observes)",
        false },
      { "level-check",
        "",
        "with --labels, --level and two views: the wrong-level check (every stage again from the result moved to each "
        "neighbouring vertebra; a move is taken only with a better value; look-alike vertebrae can fool it)",
        false },
      { "max-ct-spacing",
        "MM",
        "a CT coarser than MM along an axis is resampled (trilinear) to MM there, over the registered region, before "
        "its gradient (thick slices otherwise bias VGC and NVGC); 0: the CT's own grid",
        false,
        false,
        "1.5" },
      { "max-evaluations", "N", "metric evaluation budget", false, false, "8000" },
      { "seed", "N", "seed of the cmaes sampling", false, false, "1" },
      kThreads,
    };
    c.Run = runRegisterXRay;
    commands.push_back(c);
  }
  {
    Command c;
    c.Name = "register-us";
    c.Synopsis = "Ultrasound-to-CT registration with LC2 (Gill 2009).";
    c.Description = "rigid: OUT is one transform file mapping ultrasound world points to CT points.";
    c.Options = {
      { "ct", "CT", "CT in HU (a file, or a folder of DICOM slices)", true },
      SeriesOptionSpec(),
      { "us", "US", "ultrasound volume", true },
      { "beam-direction", "X,Y,Z", "beam direction of the linear probe (world)", true },
      { "labels", "L", "label map on the CT grid (rotation centre)", false },
      { "mode", "MODE", "rigid or groupwise", true },
      { "sigma", "S", "weight of the biomechanical term (groupwise)", false, false, "1" },
      { "optimizer", "NAME", "rigid: cmaes or one-plus-one", false, false, "cmaes" },
      { "no-level-check",
        "",
        "skip the rigid step's wrong-level check (with --labels: its first level again from the result moved one "
        "vertebra up and down; another level is taken only with a better LC2)",
        false },
      { "no-depth-check",
        "",
        "groupwise: skip the depth check before each refining level (the whole spine moved along the beam by +-1 "
        "to +-4 mm; a move is taken only with a better BCLC2)",
        false },
      { "init", "T0", "initial ultrasound-to-CT transform", false, false, "identity" },
      { "out", "OUT", "output transform (rigid) or directory (groupwise)", true },
      { "report", "R.json", "write a JSON report", false },
      { "seed", "N", "optimiser seed", false, false, "1" },
      kThreads,
    };
    for (const auto & o : UltrasoundRigidMeasureOptionSpecs(true))
    {
      c.Options.push_back(o);
    }
    c.Run = runRegisterUS;
    commands.push_back(c);
  }
  {
    Command c;
    c.Name = "register-gaussian";
    c.Synopsis = "Radiative-Gaussian reconstruction of a vertebra from biplanar X-rays, then 3D/3D registration.";
    c.Options = {
      { "ct", "CT", "CT in HU (a file, or a folder of DICOM slices)", true },
      SeriesOptionSpec(),
      { "labels", "L", "label map on the CT grid", true },
      { "level", "N", "the vertebra: label value or name (L3)", true },
      { "xray", "A.mha", "X-ray image (exactly two, each followed by its --view)", true, true },
      { "view", "A.json", "view geometry", true, true },
      { "init", "T0", "initial world-to-CT transform", false, false, "identity" },
      { "out", "T", "output transform", true },
      { "reconstruction", "R.nii.gz", "write the voxelized reconstruction (world grid)", false },
      { "report", "R.json", "write a JSON report", false },
      { "prior",
        "P.radgs",
        "the vertebra's Gaussian prior: read when the file exists, else fitted and written there",
        false,
        false,
        "fitted, not kept" },
      { "pose-measure",
        "M",
        "the reconstruction's rigid-stage similarity: gradient (gradient correlation, blind to a smooth background and "
        "to gain) or intensity (NCC after removing a quadratic background)",
        false,
        false,
        "gradient" },
      { "max-ct-spacing",
        "MM",
        "a CT coarser than MM along an axis is resampled (trilinear) to MM there, around the vertebra, before the "
        "prior's fit and the 3D/3D target; 0: the CT's own grid",
        false,
        false,
        "1.5" },
      kThreads,
    };
    c.Run = runRegisterGaussian;
    commands.push_back(c);
  }
}

} // namespace spinereg
