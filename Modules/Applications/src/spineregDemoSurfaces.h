/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef spineregDemoSurfaces_h
#define spineregDemoSurfaces_h
// The demo's 3D stage (vertebra surfaces in world space, off-screen
// renderings) lives in a plugin, libspinereg_demo_surfaces.so, that spinereg
// loads when the demo reaches that stage: the plugin links the Visualization
// module, and with it VTK, OpenGL and X11 (some 55 shared libraries), which
// no other command then loads at start-up.
#include "itkImage.h"
#include "itkRGBPixel.h"
#include "itkSpineRegTypes.h"
#include "itkXRayViewGeometry.h"

#include <string>

namespace spinereg
{
namespace demo
{
/** What the 3D stage uses of the demo's run. Null transforms and images are
 * absent (the ultrasound part is left out without UltrasoundResult). */
struct SurfacesInput
{
  const itk::spinereg::LabelImageType *     Labels{ nullptr };
  const itk::spinereg::RigidTransformType * Registered{ nullptr }; // the biplanar VGC result
  const itk::spinereg::RigidTransformType * Start{ nullptr };
  const itk::spinereg::RigidTransformType * Truth{ nullptr };
  const itk::spinereg::RigidTransformType * UltrasoundResult{ nullptr };
  const itk::Image<float, 3> *              Ultrasound{ nullptr }; // spinereg::UltrasoundImageType
  itk::Vector<double, 3>                    UltrasoundBeam;
  itk::Point<double, 3>                     WorldCentre;
  itk::XRayViewGeometry                     View; // the AP view: the renderings' camera and aspect
  std::string                               Out;  // the demo's folder (surfaces/ is written there)
};

/** What it made: surface files under Out/surfaces, and the renderings (null
 * when off-screen rendering is unavailable, WhyNotRendered then says why). */
struct SurfacesOutput
{
  size_t                                               Surfaces{ 0 };
  std::string                                          WhyNotRendered;
  itk::Image<itk::RGBPixel<unsigned char>, 2>::Pointer APStart, APRegistered, UltrasoundTruth, UltrasoundRegistered;
  size_t                                               EchoVoxels{ 0 };
};

/** The plugin's entry points (extern "C", found by name): whether it was
 * built with the Visualization module, and the stage, which throws
 * itk::ExceptionObject on failure. */
using SurfacesBuiltFunction = bool (*)();
using SurfacesFunction = void (*)(const SurfacesInput &, SurfacesOutput &);
constexpr const char * SurfacesPlugin = "libspinereg_demo_surfaces.so";
constexpr const char * SurfacesBuiltSymbol = "spineregDemoSurfacesBuilt";
constexpr const char * SurfacesSymbol = "spineregDemoSurfaces";
} // namespace demo
} // namespace spinereg

#endif
