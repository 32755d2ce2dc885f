/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkSpineRegSurfaceRendering.h"
#include "itkSpineRegSurfaceMeshVTK.h"

#include <vtkActor.h>
#include <vtkCamera.h>
#include <vtkCellArray.h>
#include <vtkImageData.h>
#include <vtkNew.h>
#include <vtkPoints.h>
#include <vtkPolyData.h>
#include <vtkPolyDataMapper.h>
#include <vtkPolyDataNormals.h>
#include <vtkProperty.h>
#include <vtkRenderWindow.h>
#include <vtkRenderer.h>
#include <vtkUnsignedCharArray.h>
#include <vtkVertexGlyphFilter.h>
#include <vtkWindowToImageFilter.h>

#ifdef SPINEREG_VISUALIZATION_HAVE_X11
#  include <X11/Xlib.h>
#endif

#include <chrono>
#include <cmath>
#include <cstdlib>
#include <thread>

namespace itk
{
namespace spinereg
{
RenderCamera
CameraFromXRayView(const XRayViewGeometry & view)
{
  RenderCamera c;
  c.Position = view.GetSource();
  c.FocalPoint = view.GetDetectorCenter();
  // Image rows run along +v (downwards in the picture), so "up" is -v.
  c.ViewUp = -view.GetDetectorV();
  const double height = view.GetSpacing()[1] * view.GetSize()[1];
  const double distance = (c.FocalPoint - c.Position).GetNorm();
  c.ViewAngleDegrees = 2.0 * std::atan(0.5 * height / distance) * 180.0 / Math::pi;
  return c;
}

bool
OffScreenRenderingAvailable(std::string * why)
{
#ifdef SPINEREG_VISUALIZATION_HAVE_X11
  const char * display = std::getenv("DISPLAY");
  if (!display || !*display)
  {
    if (why)
    {
      *why = "no X display (DISPLAY is not set; VTK 9.1 from Debian renders through X: run under xvfb-run)";
    }
    return false;
  }
  // An X server resets when its last client disconnects (Xvfb without
  // -noreset) and refuses connections meanwhile: retry for up to 3 s.
  Display * d = nullptr;
  for (int attempt = 0; attempt < 30 && !d; ++attempt)
  {
    d = XOpenDisplay(nullptr);
    if (!d)
    {
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
  }
  if (!d)
  {
    if (why)
    {
      *why = std::string("cannot open X display \"") + display + "\"";
    }
    return false;
  }
  XCloseDisplay(d);
  return true;
#else
  if (why)
  {
    why->clear();
  }
  return true;
#endif
}


RenderImageType::Pointer
RenderScene(const std::vector<RenderedSurface> & surfaces,
            const std::vector<RenderedPoints> &  points,
            const RenderCamera &                 camera,
            unsigned int                         width,
            unsigned int                         height)
{
  std::string why;
  if (!OffScreenRenderingAvailable(&why))
  {
    itkGenericExceptionMacro(<< "RenderScene: off-screen rendering is unavailable: " << why);
  }
  if (surfaces.empty() && points.empty())
  {
    itkGenericExceptionMacro(<< "RenderScene: empty scene");
  }
  if (width == 0 || height == 0 || width > 8192 || height > 8192)
  {
    itkGenericExceptionMacro(<< "RenderScene: image size " << width << "x" << height << " is out of range");
  }
  vtkNew<vtkRenderer> renderer;
  renderer->SetBackground(1.0, 1.0, 1.0);
  for (const auto & s : surfaces)
  {
    if (!s.Mesh || s.Mesh->Triangles.empty())
    {
      itkGenericExceptionMacro(<< "RenderScene: null or empty surface");
    }
    vtkNew<vtkPolyDataNormals> normals;
    normals->SetInputData(SurfaceMeshToPolyData(*s.Mesh));
    normals->SplittingOff();
    vtkNew<vtkPolyDataMapper> mapper;
    mapper->SetInputConnection(normals->GetOutputPort());
    vtkNew<vtkActor> actor;
    actor->SetMapper(mapper);
    actor->GetProperty()->SetColor(s.Colour[0], s.Colour[1], s.Colour[2]);
    actor->GetProperty()->SetOpacity(s.Opacity);
    actor->GetProperty()->SetSpecular(0.2);
    renderer->AddActor(actor);
  }
  for (const auto & cloud : points)
  {
    vtkNew<vtkPoints> pts;
    for (const auto & p : cloud.Points)
    {
      pts->InsertNextPoint(p[0], p[1], p[2]);
    }
    vtkNew<vtkPolyData> poly;
    poly->SetPoints(pts);
    vtkNew<vtkVertexGlyphFilter> glyphs;
    glyphs->SetInputData(poly);
    vtkNew<vtkPolyDataMapper> mapper;
    mapper->SetInputConnection(glyphs->GetOutputPort());
    vtkNew<vtkActor> actor;
    actor->SetMapper(mapper);
    actor->GetProperty()->SetColor(cloud.Colour[0], cloud.Colour[1], cloud.Colour[2]);
    actor->GetProperty()->SetPointSize(static_cast<float>(cloud.PointSize));
    actor->GetProperty()->LightingOff();
    renderer->AddActor(actor);
  }
  vtkCamera * cam = renderer->GetActiveCamera();
  cam->SetPosition(camera.Position[0], camera.Position[1], camera.Position[2]);
  cam->SetFocalPoint(camera.FocalPoint[0], camera.FocalPoint[1], camera.FocalPoint[2]);
  cam->SetViewUp(camera.ViewUp[0], camera.ViewUp[1], camera.ViewUp[2]);
  cam->SetViewAngle(camera.ViewAngleDegrees);
  renderer->ResetCameraClippingRange();

  vtkNew<vtkRenderWindow> window;
  window->SetOffScreenRendering(1);
  window->SetSize(static_cast<int>(width), static_cast<int>(height));
  window->AddRenderer(renderer);
  window->Render();
  vtkNew<vtkWindowToImageFilter> grab;
  grab->SetInput(window);
  grab->SetInputBufferTypeToRGB();
  grab->ReadFrontBufferOff();
  grab->Update();
  vtkImageData * image = grab->GetOutput();
  int            dims[3];
  image->GetDimensions(dims);
  if (dims[0] != int(width) || dims[1] != int(height))
  {
    itkGenericExceptionMacro(<< "RenderScene: the render window gave " << dims[0] << "x" << dims[1] << " pixels, not "
                             << width << "x" << height);
  }
  auto                      out = RenderImageType::New();
  RenderImageType::SizeType size = { { width, height } };
  out->SetRegions(size);
  out->Allocate();
  const auto * src = static_cast<const unsigned char *>(image->GetScalarPointer());
  auto *       dst = out->GetBufferPointer();
  for (unsigned y = 0; y < height; ++y)
  {
    const unsigned char * row = src + 3 * static_cast<size_t>(height - 1 - y) * width; // VTK's row 0 is the bottom
    for (unsigned x = 0; x < width; ++x)
    {
      dst[static_cast<size_t>(y) * width + x].Set(row[3 * x], row[3 * x + 1], row[3 * x + 2]);
    }
  }
  return out;
}

} // namespace spinereg
} // namespace itk
