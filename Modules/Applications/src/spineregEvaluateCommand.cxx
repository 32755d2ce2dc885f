/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
// spinereg evaluate MODE: one subcommand per mode (xray, us, groupwise,
// gaussian), each with its own options; the runs are RunEvaluateRigid
// (spineregEvaluateRigid.cxx) and RunEvaluateGroupwise.
#include "spineregArguments.h"
#include "spineregEvaluate.h"
#include "spineregGroupwise.h"

namespace spinereg
{
namespace
{
/** The evaluate modes, as bits: which modes take an option. */
enum EvaluateModeBits : unsigned
{
  XRay = 1,
  US = 2,
  Groupwise = 4,
  Gaussian = 8,
  All = 15
};

struct ModeOption
{
  unsigned   Modes;
  OptionSpec Spec;
};

/** Every option of evaluate with the modes that take it, in --help order. */
std::vector<ModeOption>
EvaluateOptions()
{
  return {
    { All, { "data", "DIR", "case directory written by spinereg phantom", true } },
    { All, { "trials", "N", "number of random starts", false, false, "10" } },
    { All, { "seed", "S", "seed of the random starts", false, false, "1" } },
    { All, { "range-mm", "X", "start offset bound per translation component", false, false, "10" } },
    { All, { "range-deg", "Y", "start offset bound per rotation angle", false, false, "10" } },
    { XRay, { "method", "M", "xray: vrt, vgr, vgc or nvgc", false, false, "vgc" } },
    { XRay, { "views", "V", "xray: ap, lat or ap,lat", false, false, "ap,lat" } },
    { XRay, { "optimizer", "NAME", "xray: best-neighbor, cmaes or powell", false, false, "best-neighbor" } },
    { XRay | Gaussian,
      { "level",
        "L3",
        "register one vertebra (xray, gaussian)",
        false,
        false,
        "xray: all; gaussian: the middle one" } },
    { All, { "threads", "N", "threads per registration", false, false, "0 = all cores" } },
    { Gaussian, { "compare-vgr", "", "gaussian: also register every start by biplanar VGR (same vertebra)", false } },
    { Gaussian, { "prior", "P.radgs", "gaussian: prior cache, read when it exists, else fitted and written", false } },
    { Gaussian,
      { "pose-measure",
        "M",
        "gaussian: the reconstruction's rigid-stage similarity, gradient (gradient correlation) or intensity (NCC "
        "after removing a quadratic background)",
        false,
        false,
        "gradient" } },
    { Groupwise,
      { "protocol",
        "P",
        "groupwise: case (register the case as it is: its ultrasound shows perturbed vertebrae) or thesis (per start, "
        "perturb the CT's vertebrae of a natural case and register them back to its ultrasound, Gill 2009 ch. 4)",
        false,
        false,
        "case" } },
    { Groupwise,
      { "levels",
        "L2-L4",
        "groupwise: register only these vertebrae (the others' voxels become unlabelled tissue)",
        false,
        false,
        "the case's us_levels, else every labelled vertebra" } },
    { Groupwise,
      { "write-perturbed",
        "DIR",
        "groupwise thesis: also write the first start's perturbed CT (with its coupling gel), labels, truth and the "
        "ultrasound as a case (for Testing/Groupwise/spinereg_gw_scan)",
        false } },
    { Groupwise,
      { "perturb-mm",
        "X",
        "groupwise thesis: per-vertebra translation bound per component, in [0, 30]",
        false,
        false,
        "5; 0 with --curve-change" } },
    { Groupwise,
      { "perturb-deg",
        "Y",
        "groupwise thesis: per-vertebra rotation bound per angle, in [0, 30]",
        false,
        false,
        "5; 0 with --curve-change" } },
    { Groupwise,
      { "curve-change",
        "DEG",
        "groupwise thesis: per start, change the CT's curvature by DEG of flexion or extension (the sense drawn per "
        "start) about the joints, shared by them with +-25 % jitter, the middle vertebra fixed (spinereg phantom "
        "--curve-change), in [0, 60]",
        false,
        false,
        "0" } },
    { Groupwise,
      { "curve-jitter",
        "DEG",
        "groupwise thesis: with --curve-change, lateral bending and axial twist per joint, uniform +-DEG, in [0, 10]",
        false,
        false,
        "2" } },
    { Groupwise,
      { "rest-pose",
        "R",
        "groupwise: springs' rest pose, ct (the CT's shape) or axial-distance (the thesis': no rotation, no lateral or "
        "AP offset, axial offset the centre distance)",
        false,
        false,
        "ct" } },
    { Groupwise,
      { "rest-shape",
        "S",
        "groupwise thesis: the spine shape the springs rest in, ct (the shape of the CT that is registered, the "
        "perturbed one: what a user has) or oracle (the CT before the perturbation, i.e. the answer: zero spring "
        "energy at the truth; for comparison only, reported as such)",
        false,
        false,
        "ct" } },
    { Groupwise,
      { "rigid-shrink",
        "LIST",
        "groupwise: evaluation-grid shrink factor of each rigid level, coarse to fine, each in [1, 16]",
        false,
        false,
        "4,2, as register-us" } },
    { Groupwise,
      { "sigmas", "LIST", "groupwise: the sigma of each groupwise row, each in [0, 1000]", false, false, "0,1,4" } },
    { Groupwise,
      { "gw-shrink",
        "LIST",
        "groupwise: evaluation-grid shrink factor of each groupwise level, coarse to fine, each in [1, 16]",
        false,
        false,
        "two levels on a grid of about 1.2 mm" } },
    { Groupwise,
      { "gw-evaluations",
        "LIST",
        "groupwise: CMA-ES evaluations per groupwise level and run (the last repeats; per vertebra on a level that "
        "--gw-search vertebra searches), each in [10, 1e7]",
        false,
        false,
        "500,900" } },
    { Groupwise,
      { "gw-restarts",
        "N",
        "groupwise: IPOP restarts of CMA-ES per run, in [0, 10], within the run's evaluation budget (each from a "
        "random point of the search range with a doubled population; the best pose wins)",
        false,
        false,
        "0" } },
    { Groupwise,
      { "gw-runs",
        "LIST",
        "groupwise: independent CMA-ES runs per groupwise level (the last repeats), each in [1, 10], each run from the "
        "level's start with its own seed and the level's whole evaluation budget (the best pose wins)",
        false,
        false,
        "1" } },
    { Groupwise,
      { "no-depth-check",
        "",
        "groupwise: skip the depth check before each refining level (the whole spine moved along the beam by +-1 to "
        "+-4 mm; a move is taken only with a better BCLC2)",
        false } },
    { XRay, { "level-check", "", "xray: the wrong-level check (register-xray --level-check; off by default)", false } },
    { XRay, { "free-depth", "", "xray, one view: search the depth too (register-xray --free-depth)", false } },
    { XRay | Gaussian,
      { "max-ct-spacing",
        "MM",
        "xray, gaussian: resample a CT coarser than MM around the vertebra before its gradient or the prior's fit "
        "(register-xray --max-ct-spacing; 0: its own grid)",
        false,
        false,
        "1.5" } },
    { US | Groupwise,
      { "no-level-check",
        "",
        "us, groupwise: skip the rigid registration's wrong-level check (its first level again from its result moved "
        "one vertebra up and down; another level is taken only with a better LC2)",
        false } },
    { US | Groupwise, UltrasoundRigidMeasureOptionSpecs(true)[0] },
    { US | Groupwise, UltrasoundRigidMeasureOptionSpecs(true)[1] },
    { Groupwise, UltrasoundRigidMeasureOptionSpecs(true)[2] },
    { Groupwise, UltrasoundRigidMeasureOptionSpecs(true)[3] },
    { Groupwise, UltrasoundRigidMeasureOptionSpecs(true)[4] },
    { Groupwise, UltrasoundRigidMeasureOptionSpecs(true)[5] },
    { Groupwise, UltrasoundRigidMeasureOptionSpecs(true)[6] },
    { Groupwise, UltrasoundRigidMeasureOptionSpecs(true)[7] },
    { Groupwise, UltrasoundRigidMeasureOptionSpecs(true)[8] },
    { Groupwise, UltrasoundRigidMeasureOptionSpecs(true)[9] },
    { Groupwise, UltrasoundRigidMeasureOptionSpecs(true)[10] },
    { XRay | US | Gaussian,
      { "write-transforms",
        "DIR",
        "xray, us, gaussian: write each trial's start and result as DIR/start_<trial>.tfm and "
        "DIR/result_<trial>.tfm (world -> CT; trials count from 0), to rerun or inspect one start",
        false } },
    { All, { "out", "TABLE.md", "write the table as Markdown", false } },
    { All, { "json", "TABLE.json", "write the results as JSON", false } },
  };
}

Command
EvaluateMode(unsigned mode, const std::string & name, const std::string & synopsis)
{
  Command c;
  c.Name = name;
  c.Synopsis = synopsis;
  for (const auto & o : EvaluateOptions())
  {
    if (o.Modes & mode)
    {
      c.Options.push_back(o.Spec);
    }
  }
  if (mode == Groupwise)
  {
    c.Run = RunEvaluateGroupwise;
  }
  else
  {
    c.Run = [name](const Arguments & a) { return RunEvaluateRigid(a, name); };
  }
  return c;
}
} // namespace

void
AddEvaluateCommand(CommandList & commands)
{
  Command c;
  c.Name = "evaluate";
  c.Synopsis = "Random-start protocol on a case: success rate, TRE per vertebra, capture range, time.";
  c.Description = "Each trial starts from the true pose of the case in --data DIR composed with a random rigid offset\n"
                  "(uniform in +-range-mm and +-range-deg per component, about the registered region's centre),\n"
                  "registers, and scores the TRE of every vertebra.";
  c.Modes = {
    EvaluateMode(XRay,
                 "xray",
                 "X-ray registration from random starts: success (bbox-TRE < 2 mm), pose errors, in-plane TRE, "
                 "mTRE, time per stage."),
    EvaluateMode(US,
                 "us",
                 "Rigid ultrasound registration (LC2) from random starts: success when every scored vertebra's TRE "
                 "< 3 mm."),
    EvaluateMode(Groupwise,
                 "groupwise",
                 "Rigid, then groupwise ultrasound registration (BCLC2) for each sigma from random starts (Gill "
                 "2009): per-vertebra TRE, success, spring energy."),
    EvaluateMode(Gaussian,
                 "gaussian",
                 "Gaussian reconstruction + 3D/3D registration of one vertebra from random starts: mTRE, the "
                 "reconstruction's SSIM and PSNR, optionally beside VGR."),
  };
  commands.push_back(c);
}

} // namespace spinereg
