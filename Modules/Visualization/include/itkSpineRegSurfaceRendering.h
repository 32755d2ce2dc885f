/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkSpineRegSurfaceRendering_h
#define itkSpineRegSurfaceRendering_h

#include "SpineRegVisualizationExport.h"
#include "itkImage.h"
#include "itkRGBPixel.h"
#include "itkSpineRegVertebraSurface.h"
#include "itkXRayViewGeometry.h"

#include <string>
#include <vector>

namespace itk
{
namespace spinereg
{
/** A pinhole camera in world space (mm).
 * \ingroup SpineRegVisualization */
struct RenderCamera
{
  Point<double, 3>  Position;
  Point<double, 3>  FocalPoint;
  Vector<double, 3> ViewUp;
  /** Vertical full view angle (degrees). */
  double ViewAngleDegrees{ 30.0 };
};

/** The camera of an X-ray view: at the source, looking at the detector
 * centre, image rows running along the detector's v axis (so the rendering is
 * framed and oriented like the X-ray image), view angle covering the
 * detector's height. */
SpineRegVisualization_EXPORT RenderCamera
CameraFromXRayView(const XRayViewGeometry & view);

/** One mesh in a scene, with its colour (RGB in [0, 1]) and opacity. */
struct RenderedSurface
{
  const SurfaceMesh *   Mesh{ nullptr };
  std::array<double, 3> Colour{ { 0.9, 0.85, 0.7 } };
  double                Opacity{ 1.0 };
};

/** A point cloud in a scene (e.g. bright ultrasound echoes). */
struct RenderedPoints
{
  std::vector<Point<double, 3>> Points;
  std::array<double, 3>         Colour{ { 1.0, 0.8, 0.1 } };
  double                        PointSize{ 3.0 };
};

/** True if this process can open an off-screen OpenGL render window. With
 * Debian's VTK 9.1 (X11 only, no OSMesa/EGL) that needs an X display: run
 * under `xvfb-run -s "-noreset"` on a machine without one (without -noreset
 * the server resets whenever its last client leaves; the check retries for a
 * few seconds). `why` receives the reason when
 * false. Never aborts (VTK would, on a missing display). */
SpineRegVisualization_EXPORT bool
OffScreenRenderingAvailable(std::string * why = nullptr);

using RenderImageType = Image<RGBPixel<unsigned char>, 2>;

/** Renders surfaces and point clouds off-screen (vtkRenderWindow with
 * OffScreenRendering on) from `camera` into a width x height RGB image (row 0
 * at the top), white background, one headlight.
 * Throws an itk::ExceptionObject when off-screen rendering is unavailable
 * (see OffScreenRenderingAvailable()), the scene is empty or a mesh is null. */
SpineRegVisualization_EXPORT RenderImageType::Pointer
                             RenderScene(const std::vector<RenderedSurface> & surfaces,
                                         const std::vector<RenderedPoints> &  points,
                                         const RenderCamera &                 camera,
                                         unsigned int                         width = 480,
                                         unsigned int                         height = 480);

} // namespace spinereg
} // namespace itk

#endif
