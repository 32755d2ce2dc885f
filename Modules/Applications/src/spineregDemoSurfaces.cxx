/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
// The plugin with spinereg demo's 3D stage (see spineregDemoSurfaces.h):
// vertebra surfaces from the label map placed in the X-ray world, written as
// .vtp and .stl, and off-screen renderings of them.
#include "spineregDemoSurfaces.h"

#include "itkImageRegionConstIteratorWithIndex.h"
#include "itkSpineRegIO.h"
#include "itkSpineRegLabelUtilities.h"
#ifdef SPINEREG_HAVE_VISUALIZATION
#  include "itkSpineRegSurfaceRendering.h"
#  include "itkSpineRegVertebraSurface.h"
#endif

#include <algorithm>
#include <array>
#include <cmath>
#include <vector>

using namespace itk::spinereg;

extern "C" bool
spineregDemoSurfacesBuilt()
{
#ifdef SPINEREG_HAVE_VISUALIZATION
  return true;
#else
  return false;
#endif
}

extern "C" void
spineregDemoSurfaces(const spinereg::demo::SurfacesInput & in, spinereg::demo::SurfacesOutput & out)
{
  out = spinereg::demo::SurfacesOutput{};
#ifdef SPINEREG_HAVE_VISUALIZATION
  const auto ctSurfaces = ExtractVertebraSurfaces(in.Labels);
  MakeDirectories(in.Out + "/surfaces");
  std::vector<SurfaceMesh> registered, atStart, atTruth, atUS;
  for (const auto & s : ctSurfaces)
  {
    registered.push_back(SurfaceToWorld(s, in.Registered));
    atStart.push_back(SurfaceToWorld(s, in.Start));
    atTruth.push_back(SurfaceToWorld(s, in.Truth));
    if (in.UltrasoundResult)
    {
      atUS.push_back(SurfaceToWorld(s, in.UltrasoundResult));
    }
    const std::string base = in.Out + "/surfaces/" + VertebraName(s.Label) + "_xray_vgc";
    WriteSurface(registered.back(), base + ".vtp");
    WriteSurface(registered.back(), base + ".stl");
  }
  out.Surfaces = ctSurfaces.size();
  if (!OffScreenRenderingAvailable(&out.WhyNotRendered))
  {
    return;
  }
  out.WhyNotRendered.clear();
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
  const auto     apCamera = CameraFromXRayView(in.View);
  const auto     size = in.View.GetSize();
  const unsigned w = 380, h = static_cast<unsigned>(std::lround(380.0 * size[1] / size[0]));
  out.APStart = RenderScene(scene(atStart, 1.0), {}, apCamera, w, h);
  out.APRegistered = RenderScene(scene(registered, 1.0), {}, apCamera, w, h);
  if (in.Ultrasound && in.UltrasoundResult)
  {
    // Bright ultrasound echoes (the top 0.2% of the field of view) as the
    // ultrasound's view of the bone surface, in the ultrasound world.
    using UltrasoundImageType = itk::Image<float, 3>;
    std::vector<float> values;
    const float *      p = in.Ultrasound->GetBufferPointer();
    const size_t       n = in.Ultrasound->GetBufferedRegion().GetNumberOfPixels();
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
      std::nth_element(values.begin(), values.begin() + static_cast<long>(0.998 * (values.size() - 1)), values.end());
      const float threshold = values[static_cast<size_t>(0.998 * (values.size() - 1))];
      itk::ImageRegionConstIteratorWithIndex<UltrasoundImageType> it(in.Ultrasound, in.Ultrasound->GetBufferedRegion());
      for (; !it.IsAtEnd(); ++it)
      {
        if (it.Get() >= threshold && it.Get() > 0.0f)
        {
          itk::Point<double, 3> q;
          in.Ultrasound->TransformIndexToPhysicalPoint(it.GetIndex(), q);
          echoes.Points.push_back(q);
        }
      }
    }
    echoes.Colour = { { 0.85, 0.1, 0.1 } };
    echoes.PointSize = 3.0;
    // Camera on the probe's side, looking along the beam at the spine.
    RenderCamera probe;
    probe.FocalPoint = in.WorldCentre;
    itk::Vector<double, 3> beam = in.UltrasoundBeam;
    beam.Normalize();
    for (unsigned d = 0; d < 3; ++d)
    {
      probe.Position[d] = in.WorldCentre[d] - 500.0 * beam[d];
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
    out.UltrasoundTruth = RenderScene(scene(atTruth, 0.6), { echoes }, probe, 380, 380);
    out.UltrasoundRegistered = RenderScene(scene(atUS, 0.6), { echoes }, probe, 380, 380);
    out.EchoVoxels = echoes.Points.size();
  }
#else
  (void)in;
  itkGenericExceptionMacro(<< "spinereg was built without the Visualization module");
#endif
}
