/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
// Integration tests of the volume-gradient module with the Projection module
// (our DRR) and the Phantom module (CT, labels, polychromatic noisy X-rays
// with scatter made by an acquisition simulator that is not our model).
#include "itkGradientVolumeFilter.h"
#include "itkSpineRegCaseTruth.h"
#include "itkSpineRegDRR.h"
#include "itkSpineRegIO.h"
#include "itkSpineRegLabelUtilities.h"
#include "itkSpineRegPhantomCase.h"
#include "itkSpineRegRigidPose.h"
#include "itkSpineRegXRayRegistration.h"
#include "itkVolumeGradientRenderingFilter.h"

#include <filesystem>

#include "gtest/gtest.h"

#include <cstdlib>
#include <iostream>
#include <unistd.h>

using namespace itk::spinereg;

namespace
{
struct PhantomCase
{
  CTImageType::Pointer                           ct;
  LabelImageType::Pointer                        labels;
  std::vector<ProjectionImageType::ConstPointer> xrays;
  std::vector<itk::XRayViewGeometry>             views;
  CaseTruth                                      truth;

  PhantomCase()
  {
    // A fresh directory in the system's temporary directory.
    std::string        tmpl = (std::filesystem::temp_directory_path() / "spinereg_vg_phantomXXXXXX").string();
    const std::string  dir = mkdtemp(tmpl.data());
    PhantomCaseOptions o;
    o.Preset = "small";
    o.Seed = 7;
    o.Levels = "L2-L4";
    o.NumberOfWorkUnits = 2;
    WritePhantomCase(dir, o);
    ct = ReadImage<CTImageType>(dir + "/ct.nii.gz", "CT");
    labels = ReadImage<LabelImageType>(dir + "/labels.nii.gz", "labels");
    for (const char * n : { "ap", "lat" })
    {
      xrays.emplace_back(ReadImage<ProjectionImageType>(dir + "/xray_" + n + ".mha", "X-ray").GetPointer());
      views.push_back(itk::XRayViewGeometry::ReadJSON(dir + "/view_" + n + ".json"));
    }
    truth = ReadCaseTruthDirectory(dir);
    std::system(("rm -rf '" + dir + "'").c_str());
  }
};

const PhantomCase &
Case()
{
  static PhantomCase c;
  return c;
}

double
Blob(const itk::Point<double, 3> & p)
{
  const double r2 = (p[0] - 4) * (p[0] - 4) + (p[1] + 3) * (p[1] + 3) + (p[2] - 2) * (p[2] - 2);
  return -1000.0 + 2000.0 * std::exp(-r2 / (2.0 * 6.0 * 6.0));
}
} // namespace

TEST(VolumeGradientIntegration, VGRMatchesFiniteDifferencesOfTheProjectionModulesDRR)
{
  // A smooth blob in air on an oblique grid, an oblique view and pose.
  auto                  ct = CTImageType::New();
  CTImageType::SizeType sz;
  sz.Fill(48);
  ct->SetRegions(sz);
  CTImageType::SpacingType sp;
  sp.Fill(1.0);
  ct->SetSpacing(sp);
  auto                       rot = MakeRigidTransform(itk::Point<double, 3>(0.0), 0.2, -0.1, 0.3, 0, 0, 0);
  CTImageType::DirectionType dir;
  for (unsigned r = 0; r < 3; ++r)
    for (unsigned c = 0; c < 3; ++c)
      dir(r, c) = rot->GetMatrix()(r, c);
  ct->SetDirection(dir);
  CTImageType::PointType origin;
  for (unsigned r = 0; r < 3; ++r)
    origin[r] = -(dir(r, 0) + dir(r, 1) + dir(r, 2)) * 23.5;
  ct->SetOrigin(origin);
  ct->Allocate();
  itk::Index<3> idx;
  for (idx[2] = 0; idx[2] < 48; ++idx[2])
    for (idx[1] = 0; idx[1] < 48; ++idx[1])
      for (idx[0] = 0; idx[0] < 48; ++idx[0])
      {
        itk::Point<double, 3> p;
        ct->TransformIndexToPhysicalPoint(idx, p);
        ct->SetPixel(idx, static_cast<float>(Blob(p)));
      }
  auto gvf = itk::GradientVolumeFilter::New();
  gvf->SetInput(ct);
  gvf->SetThresholdMode(itk::GradientVolumeFilter::ThresholdModeEnum::Absolute);
  gvf->SetThresholdValue(0.0); // run by vgr->Update() below, through its GradientVolume output
  itk::XRayViewGeometry::CArmParameters cp;
  cp.GantryAngleDegrees = 40.0;
  cp.CranioCaudalAngleDegrees = -12.0;
  cp.DetectorSize[0] = cp.DetectorSize[1] = 96;
  cp.DetectorSpacing.Fill(1.0);
  const auto view = itk::XRayViewGeometry::FromCArm(cp);
  auto       T = MakeRigidTransform(itk::Point<double, 3>(0.0), 0.05, 0.1, -0.08, 1.5, -2.0, 1.0);
  DRROptions o;
  o.Method = itk::DRRImageFilterEnums::Method::Trilinear;
  o.Step = 0.25;
  auto drr = RenderDRR(ct, view, T, o);
  auto vgr = itk::VolumeGradientRenderingFilter::New();
  vgr->SetGradientVolume(gvf->GetGradientVolume());
  vgr->SetView(view);
  vgr->SetTransform(T);
  vgr->SetStepLength(0.25);
  vgr->Update();
  const float *  d = drr->GetBufferPointer();
  const float *  du = vgr->GetGradientU()->GetBufferPointer();
  const float *  dv = vgr->GetGradientV()->GetBufferPointer();
  const unsigned n = 96;
  double         maxG = 0, maxErr = 0;
  for (unsigned j = 1; j + 1 < n; ++j)
    for (unsigned i = 1; i + 1 < n; ++i)
    {
      const double fu = 0.5 * (d[j * n + i + 1] - d[j * n + i - 1]);
      const double fv = 0.5 * (d[(j + 1) * n + i] - d[(j - 1) * n + i]);
      maxG = std::max(maxG, std::max(std::abs(fu), std::abs(fv)));
      maxErr = std::max(maxErr, std::max(std::abs(fu - du[j * n + i]), std::abs(fv - dv[j * n + i])));
    }
  ASSERT_GT(maxG, 1e-3);
  EXPECT_LT(maxErr, 0.03 * maxG) << "max |VGR - FD(DRR)| " << maxErr << " of max gradient " << maxG;
}

namespace
{
void
RecoverPhantom(XRayRegistrationMethodEnum method, unsigned nViews, int level)
{
  const auto & C = Case();
  auto         truth = C.truth.Global;
  // a known offset: 4 mm and 3 degrees on every parameter, about the centroid
  const auto centroid = level ? GetLabelInfo(C.labels, level).Centroid : truth->GetCenter();
  auto offset = MakeRigidTransform(InvertRigid(truth)->TransformPoint(centroid), 0.052, -0.052, 0.052, 4.0, -4.0, 4.0);
  auto init = ComposeRigid(truth, offset);
  std::vector<ProjectionImageType::ConstPointer> xr(C.xrays.begin(), C.xrays.begin() + nViews);
  std::vector<itk::XRayViewGeometry>             vw(C.views.begin(), C.views.begin() + nViews);
  XRayRegistrationOptions                        o;
  o.NumberOfThreads = 2;
  o.CoarsePixelMM = 4.0; // the small preset's detector has 3.2 mm pixels
  o.FinePixelMM = 3.2;
  o.SmoothingSigmaMM = { 4.0, 2.0 };
  o.InitialStep = { 4.0, 1.0 };
  auto r = RegisterXRay(
    C.ct, level ? C.labels.GetPointer() : nullptr, level, xr, vw, method, XRayOptimizerEnum::BestNeighbor, init, o);
  PointListType corners;
  if (level)
  {
    corners = GetLabelInfo(C.labels, level).Corners;
  }
  else
  {
    for (const auto & li : ComputeLabelInfo(C.labels))
      corners.insert(corners.end(), li.Corners.begin(), li.Corners.end());
  }
  const double tre0 = ComputeTargetRegistrationError(init, truth, corners);
  const double tre = ComputeTargetRegistrationError(r.Transform, truth, corners);
  std::cout << XRayRegistrationMethodToString(method) << " " << nViews << " view(s), level " << level << ": TRE "
            << tre0 << " -> " << tre << " mm, " << r.Evaluations << " evaluations, " << r.Seconds << " s" << std::endl;
  EXPECT_LT(r.MetricFinal, r.MetricInitial);
  if (nViews == 2)
  {
    EXPECT_LT(tre, 2.0) << XRayRegistrationMethodToString(method);
  }
  else
  {
    // One view cannot resolve depth (the error along its rays); what it can
    // do is recover the pose across the rays: the in-plane TRE must be small
    // and much smaller than at the start, and the depth part is what is left.
    PointListType world;
    auto          it = InvertRigid(truth);
    for (const auto & p : corners)
      world.push_back(it->TransformPoint(p));
    const double ip0 = ComputeInPlaneTargetRegistrationError(init, truth, world, vw[0]);
    const double ip = ComputeInPlaneTargetRegistrationError(r.Transform, truth, world, vw[0]);
    std::cout << "  in-plane TRE " << ip0 << " -> " << ip << " mm (3D TRE " << tre << " mm)" << std::endl;
    EXPECT_GT(ip0, 5.0);
    EXPECT_LT(ip, 2.0) << XRayRegistrationMethodToString(method);
    EXPECT_LT(ip, 0.3 * ip0) << XRayRegistrationMethodToString(method);
  }
}
} // namespace

TEST(VolumeGradientIntegration, PhantomBiplanarVGC)
{
  RecoverPhantom(XRayRegistrationMethodEnum::VGC, 2, 0);
}
TEST(VolumeGradientIntegration, PhantomSingleViewVGC)
{
  RecoverPhantom(XRayRegistrationMethodEnum::VGC, 1, 0);
}
TEST(VolumeGradientIntegration, PhantomSingleViewNormalizedVGC)
{
  RecoverPhantom(XRayRegistrationMethodEnum::NormalizedVGC, 1, 0);
}
TEST(VolumeGradientIntegration, PhantomBiplanarNormalizedVGC)
{
  RecoverPhantom(XRayRegistrationMethodEnum::NormalizedVGC, 2, 0);
}

TEST(VolumeGradientIntegration, PhantomBiplanarVGR)
{
  RecoverPhantom(XRayRegistrationMethodEnum::VGR, 2, 0);
}
TEST(VolumeGradientIntegration, PhantomBiplanarVRT)
{
  RecoverPhantom(XRayRegistrationMethodEnum::VRT, 2, 0);
}
