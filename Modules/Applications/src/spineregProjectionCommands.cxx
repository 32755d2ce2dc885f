/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
// spinereg drr: digitally reconstructed radiographs of a CT, one view or several.
#include "spineregArguments.h"

#include "itkSpineRegDRR.h"
#include "itkSpineRegIO.h"
#include "itkSpineRegRigidPose.h"

#include <algorithm>
#include <cmath>
#include <chrono>
#include <filesystem>
#include <map>
#include <sstream>
#include <stdexcept>

namespace spinereg
{
namespace
{
/** The output file of each view with --out-dir: DIR/<stem of the view file>.mha. */
std::vector<std::string>
OutputNamesInDirectory(const std::vector<std::string> & viewFiles)
{
  std::vector<std::string>           names;
  std::map<std::string, std::string> byName;
  for (const auto & v : viewFiles)
  {
    const std::string name = std::filesystem::path(v).stem().string() + ".mha";
    const auto        it = byName.find(name);
    if (it != byName.end())
    {
      throw UsageError("--view " + it->second + " and --view " + v + " would both be written to --out-dir as " + name +
                       ": give the view files different names");
    }
    byName[name] = v;
    names.push_back(name);
  }
  return names;
}

void
CheckOutputDirectory(const std::string & directory)
{
  std::error_code ec;
  if (std::filesystem::exists(directory, ec) && !std::filesystem::is_directory(directory, ec))
  {
    throw UsageError("--out-dir " + directory + ": is a file, a folder is needed");
  }
}

/** Throws unless some ray of the DRR met attenuating tissue; `viewFile`, when
 * not empty, names the view in the message. */
void
CheckSeesTheCT(const itk::spinereg::ProjectionImageType * drr, const std::string & viewFile)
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
    throw std::runtime_error("the view" + (viewFile.empty() ? std::string() : " " + viewFile) +
                             " does not see the CT: every ray misses it or crosses only air "
                             "(check the view geometry and --transform)");
  }
}

/** The --ct file as a reader that can read it in pieces (an uncompressed
 * MetaImage, say), its header read and its data complete; nullptr for
 * anything else (a compressed file, DICOM, an unreadable or odd file), which
 * ReadCTArgument then reads whole and reports on. */
itk::ImageFileReader<itk::spinereg::CTImageType>::Pointer
OpenStreamableCT(const Arguments & a)
{
  const std::string file = a.Get("ct");
  std::error_code   ec;
  if (a.Has("series") || std::filesystem::is_directory(file, ec))
  {
    return nullptr;
  }
  try
  {
    auto reader = itk::ImageFileReader<itk::spinereg::CTImageType>::New();
    reader->SetFileName(file);
    reader->UpdateOutputInformation();
    itk::ImageIOBase * io = reader->GetImageIO();
    if (io == nullptr || !io->CanStreamRead() || io->GetNumberOfDimensions() != 3)
    {
      return nullptr;
    }
    itk::spinereg::CheckImageFileIsComplete(file, *io, "CT");
    const auto * ct = reader->GetOutput();
    for (unsigned d = 0; d < 3; ++d)
    {
      if (ct->GetLargestPossibleRegion().GetSize(d) == 0 || !(ct->GetSpacing()[d] > 0.0) ||
          !std::isfinite(ct->GetSpacing()[d]))
      {
        return nullptr;
      }
    }
    return reader;
  }
  catch (const itk::ExceptionObject &)
  {
    return nullptr;
  }
}

int
runDRR(const Arguments & a)
{
  using namespace itk::spinereg;
  const auto viewFiles = a.GetAll("view");
  const bool toDirectory = a.Has("out-dir");
  if (toDirectory && a.Has("out"))
  {
    throw UsageError("--out and --out-dir exclude each other: --out for one view, --out-dir for one DRR per view");
  }
  if (!toDirectory && !a.Has("out"))
  {
    throw UsageError("missing required option --out DRR.mha (or --out-dir DIR; see spinereg drr --help)");
  }
  if (!toDirectory && viewFiles.size() != 1)
  {
    throw UsageError("--out takes one --view; for " + std::to_string(viewFiles.size()) +
                     " views use --out-dir DIR (one DRR per view)");
  }
  std::vector<std::string> outNames;
  if (toDirectory)
  {
    outNames = OutputNamesInDirectory(viewFiles);
    CheckOutputDirectory(a.Get("out-dir"));
  }
  else
  {
    CheckOutputLocations(a, { "out" });
  }
  std::vector<itk::XRayViewGeometry> views;
  for (const auto & v : viewFiles)
  {
    views.push_back(ReadView(v));
  }
  // A CT file that can be read in pieces streams into the DRR's attenuation
  // cache (read once, no CT-sized buffer), as its 16-bit integers when it
  // stores them (no conversion to float); any other is read whole. Either
  // way the DRR filter checks every voxel as it converts HU to mu.
  auto streamed = OpenStreamableCT(a);
  using ShortCTImageType = itk::Image<short, 3>;
  itk::ImageFileReader<ShortCTImageType>::Pointer shortStreamed;
  if (streamed && streamed->GetImageIO()->GetComponentType() == itk::IOComponentEnum::SHORT &&
      streamed->GetImageIO()->GetNumberOfComponents() == 1)
  {
    // The same file and ImageIO, read as its 16-bit integers.
    shortStreamed = itk::ImageFileReader<ShortCTImageType>::New();
    shortStreamed->SetFileName(a.Get("ct"));
    shortStreamed->SetImageIO(streamed->GetImageIO());
    streamed = nullptr;
  }
  itk::spinereg::CTImageType::Pointer whole;
  const itk::spinereg::CTImageType *  ct = nullptr;
  if (streamed)
  {
    ct = streamed->GetOutput();
  }
  else if (!shortStreamed)
  {
    whole = ReadCTArgument(a, "ct", false);
    ct = whole.GetPointer();
  }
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
  options.StreamInput = streamed || shortStreamed;
  const auto t0 = std::chrono::steady_clock::now();
  const auto drrs = shortStreamed ? RenderDRRs(shortStreamed->GetOutput(), views, transform.GetPointer(), options)
                                  : RenderDRRs(ct, views, transform.GetPointer(), options);
  const auto t1 = std::chrono::steady_clock::now();
  for (size_t k = 0; k < drrs.size(); ++k)
  {
    CheckSeesTheCT(drrs[k].GetPointer(), toDirectory ? viewFiles[k] : std::string());
  }
  const double ms = std::chrono::duration<double, std::milli>(t1 - t0).count();
  if (!toDirectory)
  {
    WriteImageAtomic(drrs.front().GetPointer(), a.Get("out"), false);
    PrintStatus("drr",
                "wrote " + a.Get("out") + " (" + std::to_string(views.front().GetSize()[0]) + "x" +
                  std::to_string(views.front().GetSize()[1]) + ", " + std::to_string(static_cast<long>(ms)) + " ms)");
    return 0;
  }
  const std::string directory = a.Get("out-dir");
  WriteDirectoryAtomic(directory, [&](const std::string & folder) {
    for (size_t k = 0; k < drrs.size(); ++k)
    {
      WriteImageAtomic(drrs[k].GetPointer(), (std::filesystem::path(folder) / outNames[k]).string(), false);
    }
  });
  std::ostringstream m;
  m << "wrote " << drrs.size() << " DRR" << (drrs.size() == 1 ? "" : "s") << " to " << directory << " ("
    << static_cast<long>(ms) << " ms, " << static_cast<long>(ms / static_cast<double>(drrs.size())) << " ms per view)";
  PrintStatus("drr", m.str());
  return 0;
}
} // namespace

void
AddProjectionCommands(CommandList & commands)
{
  Command c;
  c.Name = "drr";
  c.Synopsis = "Render a DRR (line integrals of attenuation) of a CT for one view, or one DRR per view.";
  c.Description =
    "Pixel values are line integrals of mu = mu_water (1 + HU/1000), clamped at 0, from the source to\n"
    "each detector pixel centre (unitless). --transform maps world (X-ray) points to CT points.\n"
    "One view: --view V.json --out DRR.mha. Several: --view A.json --view B.json ... --out-dir DIR writes\n"
    "DIR/A.mha, DIR/B.mha, ... (named after each view file's stem, which must differ), all or none; the CT is\n"
    "read and converted once for all views, and each DRR equals the one --out would write for its view.\n"
    "DRRs are written uncompressed, which is faster (a float DRR compresses poorly; docs/results/benchmarks.md);\n"
    "a .gz name (e.g. DRR.nii.gz) still compresses.";
  c.Options = {
    { "ct", "CT", "CT volume in HU (any ITK-readable file, or a folder of DICOM slices)", true },
    SeriesOptionSpec(),
    { "view", "VIEW.json", "view geometry (docs/formats.md); several with --out-dir", true, true },
    { "out", "DRR.mha", "output DRR (2D float image) of the one --view", false },
    { "out-dir", "DIR", "instead of --out: one DRR per --view, DIR/<view file stem>.mha (DIR is created)", false },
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
