/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
// spinereg geometry: build a view.json from C-arm parameters or a 3x4 matrix;
// spinereg convert: a CT (a file or a DICOM series) to another image file.
#include "spineregArguments.h"
#include "itkSpineRegIO.h"

#include <cmath>
#include <fstream>
#include <sstream>

namespace spinereg
{
namespace
{
int
runGeometry(const Arguments & a)
{
  using View = itk::XRayViewGeometry;
  const auto        size = a.GetNumbers("size", 2, { 512, 512 });
  const auto        spacing = a.GetNumbers("spacing", 2, { 0.5, 0.5 });
  View::SizeType    sz;
  View::SpacingType sp;
  for (unsigned d = 0; d < 2; ++d)
  {
    if (!(size[d] >= 1.0) || size[d] != std::floor(size[d]) || size[d] > (1 << 20))
    {
      throw UsageError("--size must be two positive integers");
    }
    sz[d] = static_cast<itk::SizeValueType>(size[d]);
    sp[d] = spacing[d];
  }
  View view;
  if (a.Has("matrix"))
  {
    if (a.Has("sad") || a.Has("sid") || a.Has("angle"))
    {
      throw UsageError("--matrix cannot be combined with --sad/--sid/--angle");
    }
    std::string text = a.Get("matrix");
    if (text.find_first_not_of("0123456789+-.eE, \t") != std::string::npos)
    {
      // A file holding the 12 numbers.
      std::ifstream in(text);
      if (!in)
      {
        throw UsageError("--matrix: \"" + text + "\" is neither 12 numbers nor a readable file");
      }
      std::stringstream ss;
      ss << in.rdbuf();
      text = ss.str();
      for (auto & c : text)
      {
        if (c == '\n' || c == '\r' || c == ';' || c == '[' || c == ']')
        {
          c = ' ';
        }
      }
    }
    const auto                 m = ParseNumbers(text, 12, "--matrix");
    View::ProjectionMatrixType P;
    for (unsigned r = 0; r < 3; ++r)
    {
      for (unsigned c = 0; c < 4; ++c)
      {
        P(r, c) = m[4 * r + c];
      }
    }
    view = View::FromProjectionMatrix(P, sp, sz);
  }
  else
  {
    View::CArmParameters p;
    p.SourceToIsocenterDistance = a.GetDouble("sad", p.SourceToIsocenterDistance);
    p.SourceToDetectorDistance = a.GetDouble("sid", p.SourceToDetectorDistance);
    if (!(p.SourceToIsocenterDistance > 0.0))
    {
      throw UsageError("--sad must be > 0 mm");
    }
    if (!(p.SourceToDetectorDistance > p.SourceToIsocenterDistance))
    {
      throw UsageError("--sid must be larger than --sad (the detector lies beyond the isocentre)");
    }
    p.GantryAngleDegrees = a.GetDouble("angle", 0.0);
    p.CranioCaudalAngleDegrees = a.GetDouble("cranio-caudal", 0.0);
    if (!(std::abs(p.GantryAngleDegrees) <= 360.0) || !(std::abs(p.CranioCaudalAngleDegrees) <= 90.0))
    {
      throw UsageError("--angle must be in [-360, 360] and --cranio-caudal in [-90, 90] degrees");
    }
    if (a.Has("isocenter"))
    {
      const auto c = a.GetNumbers("isocenter", 3);
      for (unsigned d = 0; d < 3; ++d)
      {
        p.Isocenter[d] = c[d];
      }
    }
    if (a.Has("principal-offset"))
    {
      const auto o = a.GetNumbers("principal-offset", 2);
      p.PrincipalPointOffset = { { o[0], o[1] } };
    }
    p.DetectorSize = sz;
    p.DetectorSpacing = sp;
    view = View::FromCArm(p);
  }
  if (a.Get("intensity", "line-integral") == "raw")
  {
    view.SetIntensity(View::IntensityType::Raw);
  }
  else if (a.Get("intensity", "line-integral") != "line-integral")
  {
    throw UsageError("--intensity must be line-integral or raw");
  }
  view.WriteJSON(a.Get("out"));
  PrintStatus("geometry", "wrote " + a.Get("out"));
  return 0;
}
int
runConvert(const Arguments & a)
{
  CheckOutputLocations(a, { "out" });
  auto image = ReadCTArgument(a, "in");
  itk::spinereg::WriteImageAtomic(image.GetPointer(), a.Get("out"));
  const auto size = image->GetLargestPossibleRegion().GetSize();
  PrintStatus("convert",
              "wrote " + a.Get("out") + " (" + std::to_string(size[0]) + "x" + std::to_string(size[1]) + "x" +
                std::to_string(size[2]) + ")");
  return 0;
}
} // namespace

void
AddGeometryCommands(CommandList & commands)
{
  {
    Command c;
    c.Name = "convert";
    c.Synopsis = "Convert a CT (an image file or a folder of DICOM slices) to another format (e.g. .nii.gz).";
    c.Description = "Reads the CT as every command does (a DICOM series with its rescale to HU and the checks on\n"
                    "its slice grid; a file checked to be complete) and writes it as 3D float, compressed where the\n"
                    "format allows, the output's format from its extension.";
    c.Options = {
      { "in", "CT", "CT: any ITK-readable file, or a folder of DICOM slices", true },
      SeriesOptionSpec(),
      { "out", "OUT", "output image (.nii.gz, .mha, .nrrd, ...)", true },
    };
    c.Run = runConvert;
    commands.push_back(c);
  }
  Command c;
  c.Name = "geometry";
  c.Synopsis = "Write a view.json from C-arm parameters or a 3x4 projection matrix.";
  c.Description = "The C-arm rotates about the world z axis (patient superior) through the isocentre: angle 0 is an\n"
                  "AP view (source anterior, -y in LPS), +90 a lateral view with the source on the patient's left.\n"
                  "The detector u axis lies in the axial plane, v points inferior. With --matrix, the 12 numbers\n"
                  "(row-major, pixel coordinates, positive depth in front of the source) fix source and detector;\n"
                  "--spacing then sets the detector scale.";
  c.Options = {
    { "out", "VIEW.json", "output view file", true },
    { "sad", "MM", "source to isocentre distance", false, false, "750" },
    { "sid", "MM", "source to detector distance", false, false, "1200" },
    { "angle", "DEG", "gantry angle about z", false, false, "0 (AP)" },
    { "cranio-caudal", "DEG", "tilt about the detector u axis", false, false, "0" },
    { "isocenter", "X,Y,Z", "isocentre in world mm", false, false, "0,0,0" },
    { "principal-offset", "DU,DV", "principal point offset from the detector centre (mm)", false, false, "0,0" },
    { "size", "NU,NV", "detector size in pixels", false, false, "512,512" },
    { "spacing", "SU,SV", "detector pixel spacing (mm)", false, false, "0.5,0.5" },
    { "matrix", "P|FILE", "3x4 projection matrix: 12 numbers, or a file holding them", false },
    { "intensity", "KIND", "line-integral or raw", false, false, "line-integral" },
  };
  c.Run = runGeometry;
  commands.push_back(c);
}

} // namespace spinereg
