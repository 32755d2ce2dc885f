/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
// Pose recovery from a known offset with RegisterXRay(), every method, one
// and two views. The X-rays come from vgtest::SimulateXRay (polychromatic,
// blurred, noisy, finely sampled), not from the registration model.
#include "itkCommand.h"
#include "itkImageFileReader.h"
#include "itkImageFileWriter.h"
#include "itkLinearInterpolateImageFunction.h"
#include "itkResampleImageFilter.h"
#include "itkSpineRegRigidPose.h"
#include "itkSpineRegXRayRegistration.h"
#include "itkXRayRegistrationMethod.h"
#include "itkVolumeGradientTestHelpers.h"

#include "gtest/gtest.h"

#include <numeric>

using namespace vgtest;
using namespace itk::spinereg;

namespace
{
struct Case
{
  CT::Pointer                                    ct;
  RigidTransformType::Pointer                    truth;
  RigidTransformType::Pointer                    init;
  std::vector<itk::XRayViewGeometry>             views;
  std::vector<ProjectionImageType::ConstPointer> xrays;
  PointListType                                  corners;

  Case()
  {
    ct = MakeCT(60, 1.2, VertebraHU);
    itk::Point<double, 3> c(0.0);
    truth = MakeRigidTransform(c, 0.04, -0.03, 0.06, 1.5, -2.0, 2.5);
    // start 5 mm / 4 degrees away from the truth on every parameter
    init = MakeRigidTransform(c, 0.04 + 0.07, -0.03 - 0.07, 0.06 + 0.07, 1.5 - 5.0, -2.0 + 5.0, 2.5 - 5.0);
    views = { MakeView(0.0, 0.0, 128, 1.0), MakeView(90.0, 0.0, 128, 1.0) };
    for (unsigned v = 0; v < 2; ++v)
    {
      xrays.emplace_back(SimulateXRay(ct, views[v], truth, 100 + v).GetPointer());
    }
    itk::Point<double, 3> lo, hi;
    lo[0] = -20;
    lo[1] = -20;
    lo[2] = -12;
    hi[0] = 20;
    hi[1] = 34;
    hi[2] = 12;
    corners = BoxCorners(lo, hi);
  }
};

const Case &
GetCase()
{
  static Case c;
  return c;
}

/** Mean distance on the detector (mm) between the corners projected through
 * the estimate and through the truth. */
double
ProjectionDistance(const itk::XRayViewGeometry & view,
                   const RigidTransformType *    estimate,
                   const RigidTransformType *    truth,
                   const PointListType &         ctPoints)
{
  auto   ie = InvertRigid(estimate), it = InvertRigid(truth);
  double s = 0;
  for (const auto & p : ctPoints)
  {
    double i1, j1, i2, j2;
    view.Project(ie->TransformPoint(p), i1, j1);
    view.Project(it->TransformPoint(p), i2, j2);
    s += std::hypot((i1 - i2) * view.GetSpacing()[0], (j1 - j2) * view.GetSpacing()[1]);
  }
  return s / ctPoints.size();
}

void
Recover(XRayRegistrationMethodEnum method, unsigned nViews)
{
  const auto &                                   C = GetCase();
  std::vector<ProjectionImageType::ConstPointer> xr(C.xrays.begin(), C.xrays.begin() + nViews);
  std::vector<itk::XRayViewGeometry>             vw(C.views.begin(), C.views.begin() + nViews);
  XRayRegistrationOptions                        o;
  o.NumberOfThreads = 2;
  // the whole small test object (soft-tissue ellipsoid and bone) is inside the
  // CT, so the full HU range is registered (RegisterXRay's default is a bone window)
  o.WindowMinimumHU = -1000.0;
  o.WindowMaximumHU = 3000.0;
  if (method == XRayRegistrationMethodEnum::VGR || method == XRayRegistrationMethodEnum::VRT)
  {
    // ray-cast modes: compare on 32^2 then 64^2 detectors to keep the unit test short
    // (VGR's last stage too: its VGRFinePixelMM of 2.4 mm gives the same shrink of 2)
    o.CoarsePixelMM = 4.0;
    o.FinePixelMM = 2.0;
    o.MinimumStep = 0.1;
    o.VGRMinimumStep = 0.1; // one view: VGR's default 0.2 stops short (in-plane 1.09 mm here)
  }
  const double initTRE = ComputeTargetRegistrationError(C.init, C.truth, C.corners);
  auto         r = RegisterXRay(C.ct, nullptr, 0, xr, vw, method, XRayOptimizerEnum::BestNeighbor, C.init, o);
  ASSERT_TRUE(r.Transform);
  const double tre = ComputeTargetRegistrationError(r.Transform, C.truth, C.corners);
  EXPECT_LT(r.MetricFinal, r.MetricInitial);
  EXPECT_GT(r.Evaluations, 12u);
  EXPECT_TRUE(r.Converged) << r.StopReason;
  EXPECT_GT(initTRE, 8.0);
  const std::string what = XRayRegistrationMethodToString(method) + " with " + std::to_string(nViews) + " view(s)";
  // The mean projection distance must be small in every view used; with two
  // views the 3D target error too (one view cannot see depth well).
  for (unsigned v = 0; v < nViews; ++v)
  {
    EXPECT_LT(ProjectionDistance(vw[v], r.Transform, C.truth, C.corners), 1.0) << what << " view " << v;
  }
  // The depth flag: set for one view (its direction the view's ray), clear for AP + lateral.
  EXPECT_EQ(r.DepthWeaklyDetermined, nViews == 1) << what;
  EXPECT_NEAR(r.DepthDirection.GetNorm(), 1.0, 1e-9) << what;
  if (nViews == 2)
  {
    EXPECT_LT(tre, 1.5) << what << ", initial TRE " << initTRE;
  }
  else
  {
    // One view does not observe depth (the error along its rays, which may
    // even grow): it must recover the pose across the rays.
    PointListType world;
    auto          it = InvertRigid(C.truth);
    for (const auto & p : C.corners)
    {
      world.push_back(it->TransformPoint(p));
    }
    const double ip0 = ComputeInPlaneTargetRegistrationError(C.init, C.truth, world, vw[0]);
    const double ip = ComputeInPlaneTargetRegistrationError(r.Transform, C.truth, world, vw[0]);
    std::cout << what << ": in-plane TRE " << ip0 << " -> " << ip << " mm" << std::endl;
    EXPECT_LT(ip, 1.0) << what;
    EXPECT_LT(ip, 0.15 * ip0) << what;
    // HoldDepthWithOneView: the anatomy at the pose's centre moved across the
    // view's ray, not along it.
    const auto   c = r.Transform->GetCenter();
    const auto   moved = c - InvertRigid(C.init)->TransformPoint(r.Transform->TransformPoint(c));
    const double depth = std::abs(moved * r.DepthDirection);
    std::cout << what << ": moved " << moved.GetNorm() << " mm, " << depth << " mm of it along the ray" << std::endl;
    EXPECT_GT(moved.GetNorm(), 5.0) << what;
    EXPECT_LT(depth, 1e-6) << what;
  }
  std::cout << what << ": TRE " << initTRE << " -> " << tre << " mm, " << r.Evaluations << " evaluations, " << r.Seconds
            << " s" << std::endl;
  if (method == XRayRegistrationMethodEnum::VGR && nViews == 1)
  {
    // The same on any number of threads: the pattern moves' one-member
    // batches render on every thread, the neighbour batches one member per thread.
    for (unsigned threads : { 1u, 3u })
    {
      auto ot = o;
      ot.NumberOfThreads = threads;
      const auto rt = RegisterXRay(C.ct, nullptr, 0, xr, vw, method, XRayOptimizerEnum::BestNeighbor, C.init, ot);
      EXPECT_EQ(rt.Evaluations, r.Evaluations) << threads;
      EXPECT_EQ(rt.StageEvaluations, r.StageEvaluations) << threads;
      for (unsigned i = 0; i < 6; ++i)
      {
        EXPECT_EQ(rt.Transform->GetParameters()[i], r.Transform->GetParameters()[i]) << threads << " threads, " << i;
      }
    }
  }
}
} // namespace

TEST(RegisterXRay, VGCOneView)
{
  Recover(XRayRegistrationMethodEnum::VGC, 1);
}
TEST(RegisterXRay, VGCTwoViews)
{
  Recover(XRayRegistrationMethodEnum::VGC, 2);
}
TEST(RegisterXRay, NormalizedVGCTwoViews)
{
  Recover(XRayRegistrationMethodEnum::NormalizedVGC, 2);
}
TEST(RegisterXRay, NormalizedVGCOneView)
{
  Recover(XRayRegistrationMethodEnum::NormalizedVGC, 1);
}
TEST(RegisterXRay, VGROneView)
{
  Recover(XRayRegistrationMethodEnum::VGR, 1);
}
TEST(RegisterXRay, VGRTwoViews)
{
  Recover(XRayRegistrationMethodEnum::VGR, 2);
}
TEST(RegisterXRay, VRTOneView)
{
  Recover(XRayRegistrationMethodEnum::VRT, 1);
}
TEST(RegisterXRay, VRTTwoViews)
{
  Recover(XRayRegistrationMethodEnum::VRT, 2);
}

TEST(RegisterXRay, ReportsProgressThroughITKEvents)
{
  // An ITK observer on a RegistrationProgressReporter sees one ProgressEvent
  // per iteration: evaluations, fraction and time never decrease, each names
  // its stage, and no report is better than the result.
  const auto &            C = GetCase();
  XRayRegistrationOptions o;
  o.NumberOfThreads = 2;
  o.WindowMinimumHU = -1000.0;
  o.WindowMaximumHU = 3000.0;
  auto reporter = RegistrationProgressReporter::New();
  o.Progress = reporter->GetCallback();
  std::vector<RegistrationProgress> reports;
  auto                              observer = itk::CStyleCommand::New();
  observer->SetCallback([](itk::Object * caller, const itk::EventObject &, void * data) {
    static_cast<std::vector<RegistrationProgress> *>(data)->push_back(
      static_cast<RegistrationProgressReporter *>(caller)->GetLastReport());
  });
  observer->SetClientData(&reports);
  reporter->AddObserver(itk::ProgressEvent(), observer);
  const auto r = RegisterXRay(
    C.ct, nullptr, 0, C.xrays, C.views, XRayRegistrationMethodEnum::VGC, XRayOptimizerEnum::BestNeighbor, C.init, o);
  ASSERT_GT(reports.size(), 3u);
  for (size_t k = 1; k < reports.size(); ++k)
  {
    EXPECT_GE(reports[k].Evaluations, reports[k - 1].Evaluations) << k;
    EXPECT_GE(reports[k].Fraction, reports[k - 1].Fraction) << k;
    EXPECT_EQ(reports[k].Stage.rfind("stage ", 0), 0u) << reports[k].Stage; // "stage s/n" (rounds repeat them)
    EXPECT_GE(reports[k].Seconds, reports[k - 1].Seconds) << k;
  }
  EXPECT_EQ(reports.front().Stage.rfind("stage 1/", 0), 0u) << reports.front().Stage;
  EXPECT_LE(reports.back().Fraction, 1.0);
  EXPECT_LE(reports.back().Evaluations, r.Evaluations);
  EXPECT_LE(reports.size(), r.History.size()); // one report per history entry the optimisers record
  EXPECT_GE(reports.back().BestValue, r.MetricFinal - 1e-12);
}

TEST(RegisterXRay, BadInputThrows)
{
  const auto &                                   C = GetCase();
  XRayRegistrationOptions                        o;
  std::vector<ProjectionImageType::ConstPointer> one(C.xrays.begin(), C.xrays.begin() + 1);
  // view count mismatch
  EXPECT_THROW(
    RegisterXRay(
      C.ct, nullptr, 0, one, C.views, XRayRegistrationMethodEnum::VGC, XRayOptimizerEnum::BestNeighbor, nullptr, o),
    itk::ExceptionObject);
  // threshold that keeps no voxel is impossible with a fraction, but a blank X-ray is not
  auto blank = C.views[0].AllocateImage();
  blank->FillBuffer(0.0f);
  std::vector<ProjectionImageType::ConstPointer> b{ blank.GetPointer() };
  std::vector<itk::XRayViewGeometry>             v1{ C.views[0] };
  EXPECT_THROW(
    RegisterXRay(C.ct, nullptr, 0, b, v1, XRayRegistrationMethodEnum::VGC, XRayOptimizerEnum::BestNeighbor, nullptr, o),
    itk::ExceptionObject);
  // no overlap
  auto far = MakeRigidTransform(itk::Point<double, 3>(0.0), 0, 0, 0, 0, 0, 900.0);
  EXPECT_THROW(
    RegisterXRay(C.ct, nullptr, 0, one, v1, XRayRegistrationMethodEnum::VGR, XRayOptimizerEnum::BestNeighbor, far, o),
    itk::ExceptionObject);
  EXPECT_THROW(XRayRegistrationMethodFromString("drr"), itk::ExceptionObject);
  EXPECT_EQ(XRayRegistrationMethodFromString("vgr"), XRayRegistrationMethodEnum::VGR);
}

namespace
{
/** The convergence history: one entry per stage start (cumulative, increasing
 * evaluation counts), values non-increasing within each stage, the last entry
 * the result's final value after all its evaluations; and it is in the JSON. */
void
CheckHistory(const XRayRegistrationResult & r, size_t stages)
{
  ASSERT_FALSE(r.History.empty());
  // A run of every stage per round and per wrong-level candidate (runs that
  // found the evaluation budget spent record nothing).
  ASSERT_GE(r.HistoryStageStarts.size(), stages);
  EXPECT_EQ(r.HistoryStageStarts[0], 0u);
  EXPECT_GT(r.History.size(), 2 * stages); // iterations are recorded, not only the stage ends
  size_t run = 0;
  for (size_t k = 1; k < r.History.size(); ++k)
  {
    EXPECT_GT(r.History[k].first, r.History[k - 1].first) << k;
    if (run + 1 < r.HistoryStageStarts.size() && k == r.HistoryStageStarts[run + 1])
    {
      ++run;
      continue;
    }
    EXPECT_LE(r.History[k].second, r.History[k - 1].second) << k;
  }
  EXPECT_EQ(run + 1, r.HistoryStageStarts.size());
  EXPECT_EQ(r.History.back().first, r.Evaluations);
  EXPECT_DOUBLE_EQ(r.History.back().second, r.MetricFinal);
  // the per-stage evaluations add up, and every stage took time
  ASSERT_EQ(r.StageEvaluations.size(), stages);
  ASSERT_EQ(r.StageSeconds.size(), stages);
  ASSERT_EQ(r.StageCPUSeconds.size(), stages);
  EXPECT_EQ(std::accumulate(r.StageEvaluations.begin(), r.StageEvaluations.end(), itk::SizeValueType{ 0 }),
            r.Evaluations);
  for (size_t s = 0; s < stages; ++s)
  {
    EXPECT_GT(r.StageEvaluations[s], 0u) << s;
    EXPECT_GT(r.StageSeconds[s], 0.0) << s;
    EXPECT_GE(r.StageCPUSeconds[s], 0.0) << s;
  }
  // a stage's optimiser improves on its start
  EXPECT_LT(r.History.back().second, r.History[r.HistoryStageStarts.back()].second + 1e-12);
  const std::string json = XRayRegistrationResultToJSON(r, XRayRegistrationMethodEnum::VGC);
  EXPECT_NE(json.find("\"history\""), std::string::npos);
  EXPECT_NE(json.find("\"history_stage_starts\""), std::string::npos);
  EXPECT_NE(json.find("\"stage_evaluations\""), std::string::npos);
  EXPECT_NE(json.find("\"stage_cpu_seconds\""), std::string::npos);
}

XRayRegistrationOptions
FullRangeOptions(unsigned threads)
{
  XRayRegistrationOptions o;
  o.NumberOfThreads = threads;
  o.WindowMinimumHU = -1000.0;
  o.WindowMaximumHU = 3000.0;
  return o;
}
} // namespace

TEST(RegisterXRay, PreparedCTGivesTheSameResult)
{
  // Preparing the gradient volume once and reusing it must not change the result.
  const auto & C = GetCase();
  const auto   o = FullRangeOptions(2);
  auto         direct = RegisterXRay(
    C.ct, nullptr, 0, C.xrays, C.views, XRayRegistrationMethodEnum::VGC, XRayOptimizerEnum::BestNeighbor, C.init, o);
  const auto prepared = PrepareXRayCT(C.ct, nullptr, 0, o, false, false);
  ASSERT_TRUE(prepared.Volume);
  EXPECT_EQ(prepared.Volume->Voxels.size(), direct.NumberOfSignificantVoxels);
  // Prepared for VGC: the empty-block cells without VGR's bricks; the coarse
  // stages' subset shares the dense gradient and has no cells of its own.
  EXPECT_TRUE(prepared.Volume->Octree.IsBuilt());
  EXPECT_FALSE(prepared.Volume->Octree.HasBricks());
  ASSERT_TRUE(prepared.CoarseVolume);
  EXPECT_EQ(prepared.CoarseVolume->GradientImage, prepared.Volume->GradientImage);
  EXPECT_FALSE(prepared.CoarseVolume->Octree.IsBuilt());
  EXPECT_LT(prepared.CoarseVolume->Voxels.size(), prepared.Volume->Voxels.size());
  EXPECT_GT(direct.PreprocessingSeconds, 0.0);
  CheckHistory(direct, ResolveXRayStageSchedule(prepared, o).SmoothingSigmaMM.size());
  for (int k = 0; k < 2; ++k)
  {
    auto r = RegisterXRay(
      prepared, C.xrays, C.views, XRayRegistrationMethodEnum::VGC, XRayOptimizerEnum::BestNeighbor, C.init, o);
    EXPECT_EQ(r.PreprocessingSeconds, 0.0);
    EXPECT_EQ(r.Evaluations, direct.Evaluations);
    for (unsigned i = 0; i < 6; ++i)
    {
      EXPECT_EQ(r.Transform->GetParameters()[i], direct.Transform->GetParameters()[i]) << i;
    }
  }
  // VRT needs the attenuation image and VGR the bricks, which this preparation did not build.
  EXPECT_THROW(
    RegisterXRay(
      prepared, C.xrays, C.views, XRayRegistrationMethodEnum::VRT, XRayOptimizerEnum::BestNeighbor, C.init, o),
    itk::ExceptionObject);
  EXPECT_THROW(
    RegisterXRay(
      prepared, C.xrays, C.views, XRayRegistrationMethodEnum::VGR, XRayOptimizerEnum::BestNeighbor, C.init, o),
    itk::ExceptionObject);
}

TEST(RegisterXRay, StageScheduleFromTheRegionSize)
{
  // The small test object takes the narrow schedule; a region at least
  // WideScheduleExtentMM long the wide one; a set schedule is kept.
  const auto & C = GetCase();
  const auto   o = FullRangeOptions(1);
  const auto   prepared = PrepareXRayCT(C.ct, nullptr, 0, o, false);
  EXPECT_GT(prepared.RegionExtentMM, 30.0);
  EXPECT_LT(prepared.RegionExtentMM, 72.0); // inside the 60 x 1.2 mm CT
  const auto narrow = ResolveXRayStageSchedule(prepared, o);
  EXPECT_EQ(narrow.SmoothingSigmaMM, std::vector<double>({ 2.0, 0.75 }));
  EXPECT_EQ(narrow.InitialStep, std::vector<double>({ 4.0, 1.0 }));
  PreparedXRayCT spine = prepared;
  spine.RegionExtentMM = o.WideScheduleExtentMM;
  const auto wide = ResolveXRayStageSchedule(spine, o);
  EXPECT_EQ(wide.SmoothingSigmaMM, std::vector<double>({ 4.0, 2.0, 0.75 }));
  EXPECT_EQ(wide.InitialStep, std::vector<double>({ 8.0, 4.0, 1.0 }));
  auto fixed = o;
  fixed.SmoothingSigmaMM = { 3.0 };
  fixed.InitialStep = { 2.0 };
  EXPECT_EQ(ResolveXRayStageSchedule(spine, fixed).SmoothingSigmaMM, std::vector<double>({ 3.0 }));
  fixed.InitialStep.clear();
  EXPECT_THROW(ResolveXRayStageSchedule(spine, fixed), itk::ExceptionObject);
  fixed.InitialStep = { 2.0, 1.0 };
  EXPECT_THROW(ResolveXRayStageSchedule(spine, fixed), itk::ExceptionObject);
  // RegisterXRay reports the schedule it used (one history stage per entry).
  auto few = o;
  few.MaximumEvaluations = 200;
  const auto r = RegisterXRay(
    prepared, C.xrays, C.views, XRayRegistrationMethodEnum::VGC, XRayOptimizerEnum::BestNeighbor, C.init, few);
  EXPECT_EQ(r.StageSmoothingSigmaMM, narrow.SmoothingSigmaMM);
  EXPECT_EQ(r.StageInitialStep, narrow.InitialStep);
}

TEST(RegisterXRay, CMAESRecoversThePoseTheSameOnAnyNumberOfThreads)
{
  // CMA-ES through the thread-pool population evaluator: the seed fixes the
  // result, whatever the number of threads.
  const auto & C = GetCase();
  const auto   prepared = PrepareXRayCT(C.ct, nullptr, 0, FullRangeOptions(2), false);
  const double initTRE = ComputeTargetRegistrationError(C.init, C.truth, C.corners);
  std::vector<RigidTransformType::ParametersType> results;
  for (unsigned threads : { 1u, 2u, 3u })
  {
    auto o = FullRangeOptions(threads);
    o.Seed = 11;
    auto r =
      RegisterXRay(prepared, C.xrays, C.views, XRayRegistrationMethodEnum::VGC, XRayOptimizerEnum::CMAES, C.init, o);
    const double tre = ComputeTargetRegistrationError(r.Transform, C.truth, C.corners);
    std::cout << "cmaes, " << threads << " thread(s): TRE " << initTRE << " -> " << tre << " mm, " << r.Evaluations
              << " evaluations (" << r.StopReason << ")" << std::endl;
    EXPECT_LT(tre, 1.5);
    EXPECT_LT(r.MetricFinal, r.MetricInitial);
    EXPECT_LE(r.Evaluations, o.MaximumEvaluations);
    CheckHistory(r, ResolveXRayStageSchedule(prepared, o).SmoothingSigmaMM.size());
    results.push_back(r.Transform->GetParameters());
  }
  for (size_t k = 1; k < results.size(); ++k)
  {
    for (unsigned i = 0; i < 6; ++i)
    {
      EXPECT_EQ(results[k][i], results[0][i]) << "threads run " << k << ", parameter " << i;
    }
  }
  auto o = FullRangeOptions(1);
  o.Seed = 12; // another seed: another path (the sampling really depends on it)
  auto other =
    RegisterXRay(prepared, C.xrays, C.views, XRayRegistrationMethodEnum::VGC, XRayOptimizerEnum::CMAES, C.init, o);
  bool differs = false;
  for (unsigned i = 0; i < 6; ++i)
  {
    differs = differs || other.Transform->GetParameters()[i] != results[0][i];
  }
  EXPECT_TRUE(differs);
  EXPECT_EQ(XRayOptimizerFromString("cmaes"), XRayOptimizerEnum::CMAES);
  EXPECT_EQ(XRayOptimizerToString(XRayOptimizerEnum::CMAES), "cmaes");
}

TEST(RegisterXRay, InPlaneErrorIgnoresDepthOnly)
{
  // View 0 looks along +y (source at y = -d): a translation along the ray
  // through a point is invisible, one across it is seen in full.
  const auto &                       C = GetCase();
  const auto &                       view = C.views[0];
  itk::Point<double, 3>              c(0.0);
  const auto                         truth = MakeRigidTransform(c, 0, 0, 0, 0, 0, 0);
  std::vector<itk::Point<double, 3>> one{ c };
  // the ray from the source through the origin
  auto ray = c - view.GetSource();
  ray.Normalize();
  // estimate^-1(truth(p)) - p = e  <=>  estimate(p + e) = p: a translation by -e
  auto along = MakeRigidTransform(c, 0, 0, 0, -3.0 * ray[0], -3.0 * ray[1], -3.0 * ray[2]);
  EXPECT_NEAR(ComputeInPlaneTargetRegistrationError(along, truth, one, view), 0.0, 1e-9);
  EXPECT_NEAR(ComputeTargetRegistrationError(along, truth, one), 3.0, 1e-9);
  // a unit vector across the ray
  itk::Vector<double, 3> across;
  across[0] = ray[1];
  across[1] = -ray[0];
  across[2] = 0.0;
  across.Normalize();
  auto side = MakeRigidTransform(c, 0, 0, 0, -2.0 * across[0], -2.0 * across[1], -2.0 * across[2]);
  EXPECT_NEAR(ComputeInPlaneTargetRegistrationError(side, truth, one, view), 2.0, 1e-9);
  // a mix: only the perpendicular part counts
  auto mix = MakeRigidTransform(c,
                                0,
                                0,
                                0,
                                -(2.0 * across[0] + 5.0 * ray[0]),
                                -(2.0 * across[1] + 5.0 * ray[1]),
                                -(2.0 * across[2] + 5.0 * ray[2]));
  EXPECT_NEAR(ComputeInPlaneTargetRegistrationError(mix, truth, one, view), 2.0, 1e-9);
  EXPECT_THROW(ComputeInPlaneTargetRegistrationError(mix, truth, {}, view), itk::ExceptionObject);
}

namespace
{
XRayRegistrationOptions
MethodTestOptions()
{
  XRayRegistrationOptions o;
  o.NumberOfThreads = 2;
  o.WindowMinimumHU = -1000.0; // the whole small test object (see Recover)
  o.WindowMaximumHU = 3000.0;
  return o;
}

itk::XRayRegistrationMethod::Pointer
MakeMethod(const CT * ct)
{
  const auto & C = GetCase();
  auto         method = itk::XRayRegistrationMethod::New();
  method->SetCT(ct);
  for (unsigned v = 0; v < 2; ++v)
  {
    method->SetXRay(v, C.xrays[v], C.views[v]);
  }
  method->SetInitialTransform(C.init);
  method->SetMethod(XRayRegistrationMethodEnum::VGC);
  method->SetOptions(MethodTestOptions());
  return method;
}
} // namespace

TEST(XRayRegistrationMethod, GivesRegisterXRaysResultWithEventsInAPipeline)
{
  // A lazy reader feeds the method, whose transform output drives a
  // ResampleImageFilter: one Update() at the end runs the reader, the
  // registration (the free function's result, bit for bit) and the resampling.
  const auto &      C = GetCase();
  const std::string file = testing::TempDir() + "spinereg_xray_method_ct.mha";
  itk::WriteImage(C.ct, file);
  auto reader = itk::ImageFileReader<CT>::New();
  reader->SetFileName(file);
  auto method = MakeMethod(reader->GetOutput());
  EXPECT_EQ(method->GetTransform(), nullptr);
  std::vector<double> progress;
  size_t              iterations = 0;
  auto                onProgress = itk::CStyleCommand::New();
  onProgress->SetCallback([](itk::Object * caller, const itk::EventObject &, void * data) {
    static_cast<std::vector<double> *>(data)->push_back(static_cast<itk::ProcessObject *>(caller)->GetProgress());
  });
  onProgress->SetClientData(&progress);
  method->AddObserver(itk::ProgressEvent(), onProgress);
  auto onIteration = itk::CStyleCommand::New();
  onIteration->SetCallback(
    [](itk::Object *, const itk::EventObject &, void * data) { ++*static_cast<size_t *>(data); });
  onIteration->SetClientData(&iterations);
  method->AddObserver(itk::IterationEvent(), onIteration);

  auto resample = itk::ResampleImageFilter<CT, CT>::New();
  resample->SetInput(reader->GetOutput());
  resample->SetTransformInput(method->GetTransformOutput());
  resample->UseReferenceImageOn();
  resample->SetReferenceImage(reader->GetOutput());
  resample->Update();

  // (the CT as read: MetaImage keeps the pixels exactly, the origin to its printed digits)
  const auto reference = RegisterXRay(reader->GetOutput(),
                                      nullptr,
                                      0,
                                      C.xrays,
                                      C.views,
                                      XRayRegistrationMethodEnum::VGC,
                                      XRayOptimizerEnum::BestNeighbor,
                                      C.init,
                                      MethodTestOptions());
  ASSERT_NE(method->GetTransform(), nullptr);
  EXPECT_EQ(method->GetTransform()->GetParameters(), reference.Transform->GetParameters());
  EXPECT_EQ(method->GetTransform()->GetFixedParameters(), reference.Transform->GetFixedParameters());
  EXPECT_EQ(method->GetResult().Evaluations, reference.Evaluations);
  EXPECT_LT(ComputeTargetRegistrationError(method->GetTransform(), C.truth, C.corners), 1.5);
  // One IterationEvent per progress report, the progress non-decreasing, 1 at the end.
  EXPECT_GT(iterations, 3u);
  ASSERT_GE(progress.size(), iterations);
  for (size_t k = 1; k < progress.size(); ++k)
  {
    EXPECT_GE(progress[k], progress[k - 1]) << k;
  }
  EXPECT_EQ(progress.back(), 1.0);
  EXPECT_EQ(method->GetLastProgressReport().Evaluations > 0, true);
  // The resampled CT at a world point is the CT at the result's image of it.
  auto interpolator = itk::LinearInterpolateImageFunction<CT, double>::New();
  interpolator->SetInputImage(C.ct);
  CT::IndexType index;
  index.Fill(30);
  itk::Point<double, 3> p;
  resample->GetOutput()->TransformIndexToPhysicalPoint(index, p);
  EXPECT_NEAR(
    resample->GetOutput()->GetPixel(index), interpolator->Evaluate(method->GetTransform()->TransformPoint(p)), 1e-3);
  // Nothing changed: a second Update() does not register again.
  const size_t before = iterations;
  resample->Update();
  EXPECT_EQ(iterations, before);
}

TEST(XRayRegistrationMethod, AbortFromAnObserverStopsTheRegistration)
{
  auto   method = MakeMethod(GetCase().ct);
  size_t iterations = 0;
  bool   aborted = false;
  auto   onIteration = itk::CStyleCommand::New();
  onIteration->SetCallback([](itk::Object * caller, const itk::EventObject &, void * data) {
    if (++*static_cast<size_t *>(data) == 3)
    {
      static_cast<itk::ProcessObject *>(caller)->AbortGenerateDataOn();
    }
  });
  onIteration->SetClientData(&iterations);
  method->AddObserver(itk::IterationEvent(), onIteration);
  auto onAbort = itk::CStyleCommand::New();
  onAbort->SetCallback([](itk::Object *, const itk::EventObject &, void * data) { *static_cast<bool *>(data) = true; });
  onAbort->SetClientData(&aborted);
  method->AddObserver(itk::AbortEvent(), onAbort);
  EXPECT_THROW(method->Update(), itk::ProcessAborted);
  EXPECT_EQ(iterations, 3u);
  EXPECT_TRUE(aborted);
  EXPECT_EQ(method->GetTransform(), nullptr);
}

TEST(XRayRegistrationMethod, MissingInputsThrow)
{
  const auto & C = GetCase();
  auto         noViews = itk::XRayRegistrationMethod::New();
  noViews->SetCT(C.ct);
  EXPECT_THROW(noViews->Update(), itk::ExceptionObject);
  auto noCT = itk::XRayRegistrationMethod::New();
  noCT->SetXRay(0, C.xrays[0], C.views[0]);
  EXPECT_THROW(noCT->Update(), itk::ExceptionObject);
  EXPECT_THROW(noCT->SetXRay(2, C.xrays[1], C.views[1]), itk::ExceptionObject); // views in order
}

TEST(RegisterXRay, VGRCaptureByVGCKeepsTheBetterRun)
{
  // From a start 17 deg and 8 mm off on every parameter, biplanar VGR with
  // and without the capture by VGC's coarse stages (VGRCaptureWithVGC): the
  // capture runs (more first-stage evaluations), the kept result is never
  // worse in VGR's final value, and it reaches the truth. (On this small
  // object VGR captures from there by itself; the starts the capture
  // repairs are on real-sized data: SpineReg.SharedData.XRay.RealCT.vgr.L2AllStarts.)
  const auto &          C = GetCase();
  itk::Point<double, 3> c(0.0);
  const auto start = MakeRigidTransform(c, 0.04 + 0.30, -0.03 - 0.25, 0.06 + 0.30, 1.5 - 8.0, -2.0 + 8.0, 2.5 - 8.0);
  XRayRegistrationOptions o;
  o.NumberOfThreads = 2;
  o.WindowMinimumHU = -1000.0;
  o.WindowMaximumHU = 3000.0;
  o.CoarsePixelMM = 4.0;
  o.FinePixelMM = 2.0;
  XRayRegistrationResult r[2];
  for (int capture = 0; capture < 2; ++capture)
  {
    o.VGRCaptureWithVGC = capture == 1;
    r[capture] = RegisterXRay(
      C.ct, nullptr, 0, C.xrays, C.views, XRayRegistrationMethodEnum::VGR, XRayOptimizerEnum::BestNeighbor, start, o);
    std::cout << "capture " << capture << ": TRE " << ComputeTargetRegistrationError(start, C.truth, C.corners)
              << " -> " << ComputeTargetRegistrationError(r[capture].Transform, C.truth, C.corners) << " mm, value "
              << r[capture].MetricFinal << ", " << r[capture].StageEvaluations[0] << " first-stage evaluations"
              << std::endl;
  }
  EXPECT_GT(r[1].StageEvaluations[0], r[0].StageEvaluations[0]);
  EXPECT_LE(r[1].MetricFinal, r[0].MetricFinal);
  EXPECT_LT(ComputeTargetRegistrationError(r[1].Transform, C.truth, C.corners), 1.5);
}

// A thick-voxel CT (3 mm) is resampled to MaximumCTSpacingMM before its
// gradient: the prepared grid is finer, its box and the region's centroid
// the same, and VGC started at the truth stays closer to it than on the
// CT's own coarse grid. The X-rays are those of the fine (1.2 mm) CT.
TEST(RegisterXRay, ThickVoxelCTIsResampledBeforeItsGradient)
{
  const auto & C = GetCase();
  auto         coarse = MakeCT(24, 3.0, VertebraHU);
  auto         o = FullRangeOptions(2);
  ASSERT_EQ(o.MaximumCTSpacingMM, 1.5);
  const auto fine = PrepareXRayCT(coarse, nullptr, 0, o, false, false);
  auto       own = o;
  own.MaximumCTSpacingMM = 0.0;
  const auto asIs = PrepareXRayCT(coarse, nullptr, 0, own, false, false);
  const auto spacingOf = [](const PreparedXRayCT & p) { return p.Volume->GradientImage->GetSpacing(); };
  for (unsigned d = 0; d < 3; ++d)
  {
    EXPECT_DOUBLE_EQ(spacingOf(fine)[d], 1.5);
    EXPECT_DOUBLE_EQ(spacingOf(asIs)[d], 3.0);
    EXPECT_NEAR(fine.CentroidCT[d], asIs.CentroidCT[d], 1e-9);
  }
  EXPECT_EQ(fine.Volume->GradientImage->GetLargestPossibleRegion().GetSize()[0], 48u);
  EXPECT_GT(fine.Volume->Voxels.size(), 4 * asIs.Volume->Voxels.size());
  // The same physical box: the first voxel's centre moved by half a coarse
  // voxel less half a fine one, along the CT's own axes.
  itk::ContinuousIndex<double, 3> first;
  first.Fill(-0.25);
  itk::Point<double, 3> expected;
  coarse->TransformContinuousIndexToPhysicalPoint(first, expected);
  for (unsigned d = 0; d < 3; ++d)
  {
    EXPECT_NEAR(fine.Volume->GradientImage->GetOrigin()[d], expected[d], 1e-9);
  }

  double error[2];
  for (unsigned k = 0; k < 2; ++k)
  {
    const auto r = RegisterXRay(k == 0 ? fine : asIs,
                                C.xrays,
                                C.views,
                                XRayRegistrationMethodEnum::VGC,
                                XRayOptimizerEnum::BestNeighbor,
                                C.truth,
                                k == 0 ? o : own);
    error[k] = ProjectionDistance(C.views[0], r.Transform, C.truth, C.corners) +
               ProjectionDistance(C.views[1], r.Transform, C.truth, C.corners);
  }
  std::cout << "VGC from the truth on a 3 mm CT: " << error[0] << " mm resampled, " << error[1] << " mm as it is"
            << std::endl;
  EXPECT_LT(error[0], 0.5 * error[1]);

  own.MaximumCTSpacingMM = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(PrepareXRayCT(coarse, nullptr, 0, own, false, false), itk::ExceptionObject);
}

// The first stage's candidates (FirstStageCandidates): with one round, the
// second-best first-stage result that lies apart also runs the later stages
// (more later-stage evaluations), and the result kept has a final value no
// worse than the best first-stage result's alone.
TEST(RegisterXRay, FirstStageCandidatesNeverWorsenTheRound)
{
  const auto &          C = GetCase();
  itk::Point<double, 3> c(0.0);
  const auto start = MakeRigidTransform(c, 0.04 + 0.20, -0.03 - 0.20, 0.06 + 0.20, 1.5 - 9.0, -2.0 + 9.0, 2.5 - 9.0);
  auto       o = FullRangeOptions(2);
  o.Rounds = 1;
  EXPECT_EQ(o.FirstStageCandidates, 2u);
  XRayRegistrationResult r[2];
  for (unsigned k = 0; k < 2; ++k)
  {
    o.FirstStageCandidates = k + 1;
    r[k] = RegisterXRay(
      C.ct, nullptr, 0, C.xrays, C.views, XRayRegistrationMethodEnum::VGC, XRayOptimizerEnum::BestNeighbor, start, o);
    std::cout << o.FirstStageCandidates << " candidate(s): value " << r[k].MetricFinal << ", later-stage evaluations "
              << r[k].StageEvaluations.back() << ", TRE "
              << ComputeTargetRegistrationError(r[k].Transform, C.truth, C.corners) << " mm" << std::endl;
  }
  EXPECT_EQ(r[0].StageEvaluations[0], r[1].StageEvaluations[0]);
  EXPECT_GT(r[1].StageEvaluations.back(), r[0].StageEvaluations.back());
  EXPECT_LE(r[1].MetricFinal, r[0].MetricFinal);
  EXPECT_LT(ComputeTargetRegistrationError(r[1].Transform, C.truth, C.corners), 1.5);
}
