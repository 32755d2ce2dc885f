/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
// spinereg drr: a digitally reconstructed radiograph for one view.
#include "spineregArguments.h"

#include "itkSpineRegDRR.h"
#include "itkSpineRegIO.h"
#include "itkSpineRegRigidPose.h"

#include <algorithm>
#include <chrono>
#include <stdexcept>

namespace spinereg
{
namespace
{
int
runDRR(const Arguments & a)
{
  using namespace itk::spinereg;
  CheckOutputLocations(a, { "out" });
  const auto                  view = ReadView(a.Get("view"));
  auto                        ct = ReadCTArgument(a);
  RigidTransformType::Pointer transform;
  if (a.Has("transform"))
  {
    transform = ReadRigidTransform(a.Get("transform"));
  }
  DRROptions options;
  options.Method = DRRMethodFromString(a.Get("method", "siddon"));
  options.Step = a.GetDouble("step", 0.0);
  if (a.Has("step") && !(options.Step > 0.0))
  {
    throw UsageError("--step must be a positive length in mm");
  }
  if (a.Has("threshold"))
  {
    options.UseThreshold = true;
    options.Threshold = a.GetDouble("threshold");
  }
  options.MuWater = a.GetDouble("mu-water", 0.02);
  if (!(options.MuWater > 0.0))
  {
    throw UsageError("--mu-water must be positive");
  }
  options.NumberOfThreads = ParseThreads(a);
  const auto t0 = std::chrono::steady_clock::now();
  auto       drr = RenderDRR(ct, view, transform.GetPointer(), options);
  const auto t1 = std::chrono::steady_clock::now();
  {
    const float * p = drr->GetBufferPointer();
    const size_t  n = drr->GetBufferedRegion().GetNumberOfPixels();
    float         maximum = 0.0f;
    for (size_t k = 0; k < n; ++k)
    {
      maximum = std::max(maximum, p[k]);
    }
    if (!(maximum > 0.0f))
    {
      throw std::runtime_error("the view does not see the CT: every ray misses it or crosses only air "
                               "(check the view geometry and --transform)");
    }
  }
  WriteImageAtomic(drr.GetPointer(), a.Get("out"));
  const double ms = std::chrono::duration<double, std::milli>(t1 - t0).count();
  PrintStatus("drr",
              "wrote " + a.Get("out") + " (" + std::to_string(view.GetSize()[0]) + "x" +
                std::to_string(view.GetSize()[1]) + ", " + std::to_string(static_cast<long>(ms)) + " ms)");
  return 0;
}
} // namespace

void
AddProjectionCommands(CommandList & commands)
{
  Command c;
  c.Name = "drr";
  c.Synopsis = "Render a DRR (line integrals of attenuation) of a CT for one view.";
  c.Description = "Pixel values are line integrals of mu = mu_water (1 + HU/1000), clamped at 0, from the source to\n"
                  "each detector pixel centre (unitless). --transform maps world (X-ray) points to CT points.";
  c.Options = {
    { "ct", "CT", "CT volume in HU (any ITK-readable file, or a folder of DICOM slices)", true },
    SeriesOptionSpec(),
    { "view", "VIEW.json", "view geometry (docs/cli.md)", true },
    { "out", "DRR.mha", "output DRR (2D float image)", true },
    { "method", "NAME", "siddon (exact path) or trilinear (fixed step)", false, false, "siddon" },
    { "step", "MM", "sampling step for trilinear", false, false, "half the smallest CT spacing" },
    { "threshold", "HU", "treat voxels below this HU as air", false },
    { "transform", "T.tfm", "world-to-CT rigid transform", false, false, "identity" },
    { "mu-water", "PER_MM", "attenuation of water", false, false, "0.02" },
    { "threads", "N", "number of threads", false, false, "0 = all cores" },
  };
  c.Run = runDRR;
  commands.push_back(c);
}

} // namespace spinereg
