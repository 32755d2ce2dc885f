/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
// spinereg demo's helpers (image measures, slices) and its figure stages:
// per-vertebra errors, convergence, ultrasound and reconstruction slices, 3D
// surfaces and renderings, and the summary.
#include "spineregDemo.h"

#include "itkGradientImageSimilarity.h"
#include "itkImageRegionConstIteratorWithIndex.h"
#include "itkLinearInterpolateImageFunction.h"
#include "itkResampleImageFilter.h"
#include "itkSpineRegIO.h"
#include "itkSpineRegRigidPose.h"
#include "spineregDemoSurfaces.h"

#include <dlfcn.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <iomanip>
#include <iostream>

namespace spinereg
{
namespace demo
{
double
seconds(std::chrono::steady_clock::time_point t0)
{
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

double
ncc(const ProjectionImageType * a, const ProjectionImageType * b)
{
  return NormalizedCrossCorrelation(
    a->GetBufferPointer(), b->GetBufferPointer(), a->GetBufferedRegion().GetNumberOfPixels());
}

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

std::vector<SliceSpec>
anatomicalSlices()
{
  return { { 0, 1, 2, true, "sagittal" }, { 1, 0, 2, true, "coronal" }, { 2, 0, 1, false, "axial" } };
}

std::vector<std::string>
writeSlices(const std::string &               dir,
            const std::string &               prefix,
            const CTImageType *               base,
            const itk::Index<3> &             centre,
            const std::vector<SliceContour> & contours,
            const std::vector<SliceSpec> &    specs,
            double                            low,
            double                            high)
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

void
DemoRun::ReportPerVertebraErrors()
{
  // 4. Per-vertebra errors.
  {
    std::vector<std::string> groups;
    for (const auto & info : m_Case.Info)
    {
      groups.push_back(VertebraName(info.Label));
    }
    m_Report.Section("Per-vertebra error",
                     "TRE of each vertebra (RMS over its 8 bounding-box corners) at the common start and after each "
                     "method; the groupwise methods move each vertebra by its own transform. The Gaussian route "
                     "registers one vertebra only.");
    m_Report.RawFigure(SvgBarChart(groups, m_TRESeries, m_TREValues, "TRE (mm)", 1100, 340),
                       "TRE per vertebra and method (hover a bar for its value)");
  }
}

void
DemoRun::ReportConvergence()
{
  // 5. Convergence: metric against evaluations, from each result's History.
  m_Report.Section("Optimiser convergence",
                   "Best value so far of each optimiser's measure (lower is better, as the optimiser sees it) against "
                   "the number of metric evaluations, from the History of each registration result. Colours and "
                   "dashed lines mark stages (coarse-to-fine levels) whose measure differs (smoothing, grid, voxel "
                   "set), so values compare within a stage only.");
  {
    std::vector<std::string>              plots, captions;
    std::vector<std::vector<std::string>> rows;
    for (const auto & c : m_Convergence)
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
    m_Report.RawFigures(plots, captions);
    m_Report.Table({ "method", "measure", "first record", "final value", "evaluations" }, rows);
  }
}

void
DemoRun::ReportUltrasoundSlices()
{
  // 6. Ultrasound slices with CT bone contours before and after.
  if (m_Ultrasound && m_UltrasoundResult)
  {
    RunStage("ultrasound slices", [&]() {
      const auto    beforeCT = resampleThrough(m_CT, m_Start, m_Ultrasound);
      const auto    afterCT = resampleThrough(m_CT, m_UltrasoundResult, m_Ultrasound);
      const auto    truthCT = resampleThrough(m_CT, m_Truth.Global, m_Ultrasound);
      itk::Index<3> centre;
      m_Ultrasound->TransformPhysicalPointToIndex(m_WorldCentre, centre);
      const double bone = 250.0;
      const auto   names = writeSlices(
        m_Out,
        "us_slices",
        m_Ultrasound,
        centre,
        { { beforeCT, bone, 230, 40, 40 }, { truthCT, bone, 60, 120, 255 }, { afterCT, bone, 40, 220, 60 } },
        ultrasoundSlices(m_Ultrasound, m_UltrasoundBeam));
      m_Report.Section("Ultrasound with CT bone contours",
                       "Three orthogonal slices of the ultrasound volume through the spine's centre, with the contour "
                       "of the CT's bone (> 250 HU) resampled through the start pose (red), the true pose (blue) and "
                       "the LC2 rigid result (green).");
      m_Report.Figure(names,
                      { "longitudinal: along the spine, depth downwards",
                        "transverse: across the spine, depth downwards",
                        "coronal: at the spine's depth, superior up" });
      return "3 slices";
    });
  }
}

void
DemoRun::ReportReconstruction()
{
  // 7. Gaussian reconstruction beside the truth.
  if (m_Gaussian.Reconstruction)
  {
    RunStage("reconstruction slices", [&]() {
      const auto * pose = m_Truth.Vertebrae.count(m_GaussianLevel) ? m_Truth.Vertebrae.at(m_GaussianLevel).GetPointer()
                                                                   : m_Truth.Global.GetPointer();
      GaussianRegistrationOptions go;
      auto target = ComputeVertebraAttenuation(m_CT, m_Case.Labels, m_GaussianLevel, go.PriorFit.MuWater, 4.0, 0.0);
      auto resample = itk::ResampleImageFilter<DensityImageType, DensityImageType>::New();
      resample->SetInput(target);
      resample->SetTransform(pose);
      resample->SetInterpolator(itk::LinearInterpolateImageFunction<DensityImageType, double>::New());
      resample->SetOutputParametersFromImage(m_Gaussian.Reconstruction);
      resample->SetDefaultPixelValue(0.0f);
      resample->Update();
      DensityImageType::Pointer truthVolume = resample->GetOutput();
      WriteImageAtomic(m_Gaussian.Reconstruction.GetPointer(), m_Out + "/gaussian_reconstruction.nii.gz");
      WriteImageAtomic(truthVolume.GetPointer(), m_Out + "/gaussian_truth.nii.gz");
      const double psnr = ComputeImagePSNR(m_Gaussian.Reconstruction, truthVolume);
      const double ssim = ComputeImageSSIM(m_Gaussian.Reconstruction, truthVolume);
      float        high = 0.0f;
      for (size_t k = 0; k < truthVolume->GetBufferedRegion().GetNumberOfPixels(); ++k)
      {
        high = std::max(high, truthVolume->GetBufferPointer()[k]);
      }
      const auto    size = m_Gaussian.Reconstruction->GetLargestPossibleRegion().GetSize();
      itk::Index<3> centre;
      for (unsigned d = 0; d < 3; ++d)
      {
        centre[d] = static_cast<itk::IndexValueType>(size[d] / 2);
      }
      const auto rec = writeSlices(
        m_Out, "gaussian_reconstruction", m_Gaussian.Reconstruction, centre, {}, anatomicalSlices(), 0.0, high);
      const auto tru = writeSlices(m_Out, "gaussian_truth", truthVolume, centre, {}, anatomicalSlices(), 0.0, high);
      m_Report.Section("Gaussian reconstruction of " + VertebraName(m_GaussianLevel),
                       "Central slices of the voxelized reconstruction from the two X-rays (top) and of the truth, the "
                       "CT vertebra's attenuation above water seen through the true pose on the same world grid "
                       "(bottom), on one grey scale. PSNR " +
                         FormatNumber(psnr, 2) + " dB, SSIM " + FormatNumber(ssim, 3) + "; " +
                         std::to_string(m_Gaussian.NumberOfGaussians) + " Gaussians.");
      m_Report.Figure(rec, { "reconstruction, sagittal", "reconstruction, coronal", "reconstruction, axial" });
      m_Report.Figure(tru, { "truth, sagittal", "truth, coronal", "truth, axial" });
      return "PSNR " + FormatNumber(psnr, 1) + " dB, SSIM " + FormatNumber(ssim, 3);
    });
  }
}

void
DemoRun::ReportSurfaces()
{
  // 8. 3D: vertebra surfaces in world space and off-screen renderings, by the
  // plugin, loaded here only (and kept: VTK is not made to be unloaded), so
  // that no other command loads VTK.
  void *     plugin = dlopen(SurfacesPlugin, RTLD_NOW | RTLD_LOCAL);
  const auto built =
    plugin != nullptr ? reinterpret_cast<SurfacesBuiltFunction>(dlsym(plugin, SurfacesBuiltSymbol)) : nullptr;
  const auto surfaces =
    plugin != nullptr ? reinterpret_cast<SurfacesFunction>(dlsym(plugin, SurfacesSymbol)) : SurfacesFunction{};
  if (built == nullptr || surfaces == nullptr)
  {
    const char *      error = dlerror();
    const std::string why = error ? error : "no entry point";
    if (m_VGCResult)
    {
      RunStage("3D surfaces and renderings",
               [&]() -> std::string { itkGenericExceptionMacro(<< "cannot load " << SurfacesPlugin << ": " << why); });
    }
    return;
  }
  if (!built())
  {
    m_Report.Section("3D",
                     "This spinereg was built without the Visualization module (VTK 9 not found): no surfaces "
                     "or 3D renderings.");
    return;
  }
  if (!m_VGCResult)
  {
    return;
  }
  SurfacesInput in;
  in.Labels = m_Case.Labels;
  in.Registered = m_VGCResult;
  in.Start = m_Start;
  in.Truth = m_Truth.Global;
  in.UltrasoundResult = m_UltrasoundResult;
  in.Ultrasound = m_Ultrasound;
  in.UltrasoundBeam = m_UltrasoundBeam;
  in.WorldCentre = m_WorldCentre;
  in.View = m_Views[0];
  in.Out = m_Out;
  SurfacesOutput out;
  RunStage("3D surfaces and renderings", [&]() {
    surfaces(in, out);
    m_Report.Section("3D: registered vertebrae",
                     "Vertebra surfaces from the label map (discrete flying edges, windowed-sinc smoothing, quadric "
                     "decimation) placed in the X-ray world by the biplanar VGC result (the inverse of its "
                     "world-to-CT transform): surfaces/<level>_xray_vgc.vtp and .stl open in ParaView or 3D Slicer "
                     "in the X-rays' world frame.");
    if (!out.APStart)
    {
      m_Report.Paragraph("3D renderings skipped: " + out.WhyNotRendered + ".");
      return std::to_string(out.Surfaces) + " surfaces written, no renderings (" + out.WhyNotRendered + ")";
    }
    WritePNG(out.APStart, m_Out + "/render_ap_start.png");
    WritePNG(out.APRegistered, m_Out + "/render_ap_vgc.png");
    m_Report.Figure({ "xray_ap.png", "render_ap_start.png", "render_ap_vgc.png" },
                    { "AP X-ray",
                      "vertebrae at the start pose, seen from the AP source",
                      "vertebrae after biplanar VGC, seen from the AP source (compare with the X-ray)" });
    if (out.UltrasoundTruth)
    {
      WritePNG(out.UltrasoundTruth, m_Out + "/render_us_truth.png");
      WritePNG(out.UltrasoundRegistered, m_Out + "/render_us_lc2.png");
      m_Report.Section("3D: ultrasound bone echoes against the CT surfaces",
                       "Red points: the brightest voxels of the ultrasound's field of view (its top 0.2%, with every "
                       "voxel tied at the top value of the 8-bit image: " +
                         std::to_string(out.EchoVoxels) +
                         " voxels, bone echoes and saturated speckle), seen from the probe's side along the beam; "
                         "the CT vertebra "
                         "surfaces placed by the true pose (left) and by the LC2 rigid result (right).");
      m_Report.Figure({ "render_us_truth.png", "render_us_lc2.png" },
                      { "CT surfaces at the true pose", "CT surfaces at the LC2 rigid result" });
    }
    return std::to_string(out.Surfaces) + " surfaces written, renderings done";
  });
}

void
DemoRun::ReportSummary()
{
  m_Report.Section("Summary");
  std::vector<std::vector<std::string>> rows;
  for (const auto & r : m_Summary)
  {
    rows.push_back({ r.Stage, r.Result, r.Time });
  }
  m_Report.Table({ "stage", "result", "time" }, rows);
  m_Report.Write(m_Out + "/report.html");

  size_t stageWidth = 0, resultWidth = 0;
  for (const auto & r : m_Summary)
  {
    stageWidth = std::max(stageWidth, r.Stage.size());
    resultWidth = std::max(resultWidth, r.Result.size());
  }
  std::cout << "\nSummary\n";
  for (const auto & r : m_Summary)
  {
    std::cout << "  " << std::left << std::setw(static_cast<int>(stageWidth + 2)) << r.Stage
              << std::setw(static_cast<int>(resultWidth + 2)) << r.Result << r.Time << "\n";
  }
}

} // namespace demo
} // namespace spinereg
