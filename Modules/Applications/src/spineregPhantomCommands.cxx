/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
// spinereg phantom: the synthetic lumbar-spine case of docs/cli.md.
#include "spineregArguments.h"
#include "itkSpineRegIO.h"
#include "itkSpineRegLabelUtilities.h"

#include "itkSpineRegPhantomCase.h"
#include "itkUltrasoundAcquisitionSimulator.h"

#include <chrono>
#include <cmath>

namespace spinereg
{
itk::spinereg::PhantomCaseOptions
PhantomOptionsFromArguments(const Arguments & a)
{
  itk::spinereg::PhantomCaseOptions o;
  // Each number checked here, by its option's name (the library checks the same ranges in its own words).
  const long seed = a.GetInt("seed", 1);
  if (seed < 0 || seed > 0xffffffffL)
  {
    throw UsageError("--seed must be an integer in [0, 2^32)");
  }
  o.Seed = static_cast<unsigned>(seed);
  o.Levels = a.Get("levels", o.Levels);
  o.CurvatureDegrees = a.GetDoubleInRange("curvature", o.CurvatureDegrees, -90.0, 90.0);
  if (a.Has("perturb-mm") != a.Has("perturb-deg"))
  {
    throw UsageError("--perturb-mm and --perturb-deg go together");
  }
  o.PerturbMM = a.GetDouble("perturb-mm", 0.0);
  o.PerturbDegrees = a.GetDouble("perturb-deg", 0.0);
  if (o.PerturbMM < 0.0 || o.PerturbDegrees < 0.0)
  {
    throw UsageError("--perturb-mm and --perturb-deg must be >= 0");
  }
  o.CurveChangeDegrees = a.GetDouble("curve-change", 0.0);
  o.CurveChangeJitterDegrees = a.GetDouble("curve-jitter", o.CurveChangeJitterDegrees);
  if (!(std::abs(o.CurveChangeDegrees) <= 60.0))
  {
    throw UsageError("--curve-change must be in [-60, 60] degrees");
  }
  if (!(o.CurveChangeJitterDegrees >= 0.0 && o.CurveChangeJitterDegrees <= 10.0))
  {
    throw UsageError("--curve-jitter must be in [0, 10] degrees");
  }
  if (a.Has("curve-jitter") && !a.Has("curve-change"))
  {
    throw UsageError("--curve-jitter needs --curve-change");
  }
  o.GlobalMM = a.GetDoubleInRange("global-mm", o.GlobalMM, 0.0, 50.0);
  o.GlobalDegrees = a.GetDoubleInRange("global-deg", o.GlobalDegrees, 0.0, 45.0);
  o.Preset = a.Get("size", o.Preset);
  if (o.Preset != "full" && o.Preset != "small")
  {
    throw UsageError("--size must be full or small");
  }
  o.NoiseSigmaHU = a.GetDoubleInRange("noise-hu", o.NoiseSigmaHU, 0.0, 1000.0);
  o.CTCropMarginMM = a.GetDoubleInRange("ct-crop-mm", o.CTCropMarginMM, 0.0, 500.0);
  const long det = a.GetInt("detector-size", 0);
  if (det < 0 || det > 4096)
  {
    throw UsageError("--detector-size must be in [1, 4096]");
  }
  o.DetectorSize = static_cast<unsigned>(det);
  o.DetectorSpacingMM = a.GetDoubleInRange("detector-spacing", 0.0, 0.0, 100.0);
  o.PhotonsPerPixel = a.GetDoubleInRange("photons", o.PhotonsPerPixel, 0.0, 1e12);
  o.ScatterToPrimaryRatio = a.GetDoubleInRange("scatter", o.ScatterToPrimaryRatio, 0.0, 10.0);
  o.TubeVoltageKVp = a.GetDoubleInRange("kvp", o.TubeVoltageKVp, 40.0, 150.0);
  o.NumberOfWorkUnits = ParseThreads(a);
  return o;
}

std::vector<OptionSpec>
PhantomOptionSpecs()
{
  return {
    { "seed", "N", "seed of every random choice (noise, poses)", false, false, "1" },
    { "levels", "L1-L5", "vertebral levels", false, false, "L1-L5" },
    { "curvature", "DEG", "total lordosis spread over the levels", false, false, "20" },
    { "perturb-mm", "X", "per-vertebra perturbation, uniform +-X mm per axis", false, false, "0" },
    { "perturb-deg", "Y", "per-vertebra perturbation, uniform +-Y degrees per angle", false, false, "0" },
    { "curve-change",
      "DEG",
      "curvature change between the CT and the ultrasound/X-ray anatomy (supine CT, prone operation): the vertebrae "
      "rotate about their joints (midpoints of neighbouring vertebral centres), the middle one fixed, DEG of "
      "flexion-extension in all (positive: more lordosis), shared by the joints with +-25 % jitter",
      false,
      false,
      "0" },
    { "curve-jitter",
      "DEG",
      "with --curve-change: lateral bending and axial twist per joint, uniform +-DEG",
      false,
      false,
      "2" },
    { "global-mm", "X", "global pose offset bound (mm)", false, false, "3" },
    { "global-deg", "Y", "global pose offset bound (degrees)", false, false, "3" },
    { "size", "PRESET", "full (0.7x0.7x1 mm CT) or small (2 mm, fast)", false, false, "full" },
    { "noise-hu", "SIGMA", "CT noise standard deviation (HU)", false, false, "15" },
    { "ct-crop-mm",
      "MM",
      "write the CT and labels cropped to the vertebrae's box grown by MM across the spine (its length kept) while the "
      "X-rays image the whole body, as a clinical CT lacks what the X-rays see, in [0, 500]",
      false,
      false,
      "0: the whole CT" },
    { "detector-size", "N", "detector pixels per axis", false, false, "preset: 512 full, 96 small" },
    { "detector-spacing", "MM", "detector pixel spacing", false, false, "preset: 0.6 full, 3.2 small" },
    { "photons", "N0", "incident photons per detector pixel", false, false, "1e5" },
    { "scatter", "SPR", "scatter-to-primary ratio", false, false, "0.2" },
    { "kvp", "KV", "tube voltage", false, false, "100" },
    { "threads", "N", "number of threads", false, false, "0 = all cores" },
  };
}

namespace
{
int
runPhantom(const Arguments & a)
{
  auto o = PhantomOptionsFromArguments(a);
  // With --ct, a given CT and label map take the synthetic spine's place.
  using itk::spinereg::LabelImageType;
  itk::spinereg::CTImageType::Pointer ct;
  LabelImageType::Pointer             labels;
  if (a.Has("ct") != a.Has("labels"))
  {
    throw UsageError("--ct and --labels go together");
  }
  if (a.Has("label-convention") && !a.Has("labels"))
  {
    throw UsageError("--label-convention needs --ct and --labels");
  }
  if (a.Has("ct"))
  {
    if (a.Has("curvature"))
    {
      throw UsageError("--curvature shapes the synthetic spine: not with --ct");
    }
    const std::string convention = a.Get("label-convention", "verse");
    if (convention != "verse" && convention != "totalsegmentator")
    {
      throw UsageError("--label-convention must be verse or totalsegmentator");
    }
    ct = ReadCTArgument(a);
    labels = itk::spinereg::ReadImage<LabelImageType>(a.Get("labels"), "label map");
    itk::spinereg::CheckLabelMapMatches(ct, labels);
    if (convention == "totalsegmentator")
    {
      labels = itk::spinereg::RelabelTotalSegmentatorVertebrae(labels);
    }
  }
  ProgressPrinter::Pointer progress = ProgressPrinter::New();
  std::string              stage;
  o.Progress = [&](const std::string & s, double f) {
    if (s != stage)
    {
      stage = s;
      progress->SetStage("phantom", s);
    }
    progress->Report(f);
  };
  const auto t0 = std::chrono::steady_clock::now();
  // The case appears as a whole: written into a temporary folder, then renamed.
  itk::spinereg::WriteDirectoryAtomic(a.Get("out"), [&](const std::string & folder) {
    if (ct)
    {
      itk::spinereg::WriteCTCase(folder, ct, labels, o);
    }
    else
    {
      itk::spinereg::WritePhantomCase(folder, o);
    }
    progress->Done();
    if (!ct && !a.Has("no-ultrasound"))
    {
      progress->SetStage("phantom", "ultrasound");
      itk::spinereg::UltrasoundCaseOptions us;
      us.NumberOfWorkUnits = o.NumberOfWorkUnits;
      itk::spinereg::WriteUltrasoundCase(folder, o, us);
      progress->Report(1.0);
      progress->Done();
    }
  });
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  PrintStatus("phantom",
              "wrote case " + a.Get("out") + " (" + (ct ? "the given CT, X-rays only, " : "") + o.Levels + ", " +
                o.Preset + ", " + std::to_string(static_cast<int>(s * 10) / 10.0).substr(0, 4) + " s)");
  return 0;
}
} // namespace

void
AddPhantomCommands(CommandList & commands)
{
  Command c;
  c.Name = "phantom";
  c.Synopsis = "Write a synthetic lumbar-spine case: CT, labels, AP and lateral X-rays, views, truth.";
  c.Description =
    "Writes DIR/ct.nii.gz (HU), DIR/labels.nii.gz (VerSe labels, L1 = 20 ... L5 = 24), DIR/xray_ap.mha and\n"
    "DIR/xray_lat.mha (polychromatic, scatter, Poisson noise, detector blur; line-integral domain) with\n"
    "DIR/view_ap.json and DIR/view_lat.json, and DIR/truth.json (world-to-CT poses, global and per vertebra), and "
    "DIR/us.nii.gz with DIR/us.json (a\n"
    "freehand-like 3D ultrasound over the posterior elements: speckle, PSF, shadows, attenuation).\n"
    "With --ct CT --labels L the same simulator images a given patient CT instead (X-rays only): the poses drawn\n"
    "as for the phantom about the centroids of --levels' labels, the X-rays of the whole given CT, the CT written\n"
    "with --noise-hu of noise and, with --ct-crop-mm, cropped across the spine.";
  c.Options = PhantomOptionSpecs();
  c.Options.insert(c.Options.begin(), { "out", "DIR", "case directory (created)", true });
  c.Options.push_back({ "no-ultrasound", "", "skip us.nii.gz / us.json" });
  c.Options.push_back(
    { "ct",
      "CT",
      "image the given CT (HU) instead of the synthetic spine: the X-rays of the whole CT (HU as water "
      "and cortical bone, 1250 HU all bone), the CT written with --noise-hu of noise and cropped by "
      "--ct-crop-mm; the poses from --seed, --global-*, --perturb-*, --curve-*; no ultrasound" });
  c.Options.push_back(
    { "labels", "L", "with --ct: its vertebra label map (on the CT's grid); --levels name its labels" });
  c.Options.push_back(
    { "label-convention",
      "C",
      "with --ct: verse (L1 = 20 ... L5 = 24, or 1..5 = L1..L5) or totalsegmentator (31 = L1 ... 27 = "
      "L5, written as VerSe)",
      false,
      false,
      "verse" });
  c.Run = runPhantom;
  commands.push_back(c);
}

} // namespace spinereg
