/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkUltrasoundTestHelpers.h"

#include "itkCommand.h"
#include "itkUltrasoundRigidRegistrationMethod.h"


using namespace ultrasound_test;

// --- Rigid registration ---------------------------------------------------------------

namespace
{
/** The History contract: one level start per level, evaluations non-decreasing
 * (cumulative), values non-increasing within a level, ending at MetricFinal. */
void
ExpectValidHistory(const itk::spinereg::UltrasoundRigidRegistrationResult & result, size_t levels)
{
  ASSERT_FALSE(result.History.empty());
  ASSERT_EQ(result.HistoryLevelStarts.size(), levels);
  EXPECT_EQ(result.HistoryLevelStarts[0], 0u);
  EXPECT_GT(result.History.size(), 2 * levels); // more than the level starts: one entry per generation
  for (size_t k = 1; k < result.History.size(); ++k)
  {
    EXPECT_GE(result.History[k].first, result.History[k - 1].first) << k;
    const bool levelStart = std::find(result.HistoryLevelStarts.begin(), result.HistoryLevelStarts.end(), k) !=
                            result.HistoryLevelStarts.end();
    if (!levelStart)
    {
      EXPECT_LE(result.History[k].second, result.History[k - 1].second) << k;
    }
  }
  EXPECT_EQ(result.History.back().first, result.Evaluations);
  EXPECT_DOUBLE_EQ(result.History.back().second, result.MetricFinal);
  // The first entry is the start pose on the coarse grid; the first level improves on it.
  const size_t firstLevelEnd = levels > 1 ? result.HistoryLevelStarts[1] - 1 : result.History.size() - 1;
  EXPECT_LT(result.History[firstLevelEnd].second, result.History[0].second);
}
} // namespace

namespace
{
/** The rigid registration tests' case: the spine scene, a true pose (ultrasound world -> CT) about c,
 * the independent ultrasound model's image at it, and TRE corners about c. */
struct RigidCase
{
  SpineScene                                 Scene;
  PointType                                  C;
  itk::spinereg::RigidTransformType::Pointer Truth;
  UltrasoundImageType::Pointer               US;
  itk::spinereg::PointListType               Corners;
};

RigidCase
MakeRigidCase()
{
  RigidCase r;
  r.Scene = MakeSpineScene();
  r.C[0] = 45;
  r.C[1] = 50;
  r.C[2] = 35;
  r.Truth = itk::spinereg::MakeRigidTransform(r.C, 0.03, -0.02, 0.05, 2.0, -1.0, 1.5);
  r.US = MakeUltrasoundLike(r.Scene.CT, r.Truth, 11);
  r.Corners = itk::spinereg::BoxCorners(r.C - Vec(20, 35, 15), r.C + Vec(20, 35, 15));
  return r;
}
} // namespace

TEST(UltrasoundRigidRegistration, RecoversThePoseFromTenMillimetresTenDegrees)
{
  const auto   k = MakeRigidCase();
  const auto & scene = k.Scene;
  const auto & c = k.C;
  const auto & truth = k.Truth;
  const auto & us = k.US;
  const auto & corners = k.Corners;
  // Start 10 mm / 10 degrees away (norms).
  const double deg = itk::Math::pi / 180.0;
  auto         offset = itk::spinereg::MakeRigidTransform(c, 6.0 * deg, -5.0 * deg, 6.0 * deg, 6.0, -5.0, 6.0);
  auto         init = itk::spinereg::ComposeRigid(truth, offset);
  itk::spinereg::UltrasoundRigidRegistrationOptions options;
  auto result = itk::spinereg::RegisterUltrasoundRigid(scene.CT, us, Vec(0, 0, 1), scene.Labels, init, options);
  ASSERT_TRUE(result.Transform);
  const double treInit = itk::spinereg::ComputeTargetRegistrationError(init, truth, corners);
  const double tre = itk::spinereg::ComputeTargetRegistrationError(result.Transform, truth, corners);
  std::cout << "initial TRE " << treInit << " mm, final TRE " << tre << " mm, metric " << result.MetricInitial << " -> "
            << result.MetricFinal << ", " << result.Evaluations << " evaluations, " << result.Seconds << " s, "
            << result.StopReason << std::endl;
  EXPECT_GT(treInit, 9.0);
  EXPECT_LT(tre, 3.0); // the protocol's success criterion
  EXPECT_LT(result.MetricFinal, result.MetricInitial);
  EXPECT_GT(result.Evaluations, 10u);
  // The first level's independent runs: their evaluations all count, the History spans them.
  EXPECT_GT(result.Evaluations, static_cast<itk::SizeValueType>(options.FirstLevelRuns) * 900u);
  ExpectValidHistory(result, options.ShrinkFactors.size());
  // On the right level the wrong-level check (on by default) keeps the registration's own result, unchanged,
  // and counts the evaluations of its two first-level searches.
  EXPECT_EQ(result.LevelShift, 0);
  EXPECT_NE(result.StopReason.find("level check"), std::string::npos);
  options.CheckNeighbouringLevels = false;
  const auto own = itk::spinereg::RegisterUltrasoundRigid(scene.CT, us, Vec(0, 0, 1), scene.Labels, init, options);
  EXPECT_EQ(own.Transform->GetParameters(), result.Transform->GetParameters());
  EXPECT_EQ(own.Transform->GetCenter(), result.Transform->GetCenter());
  EXPECT_EQ(own.MetricFinal, result.MetricFinal);
  EXPECT_GE(result.Evaluations, own.Evaluations + 2 * (options.NeighbouringLevelEvaluations - 30u));
}

TEST(UltrasoundRigidRegistration, TheLevelCheckRecoversAStartOneVertebraOff)
{
  // The scene's three vertebrae are 30 mm apart along y. A start one vertebra off (plus a few mm / deg)
  // puts the truth beyond the search range (+-25 mm of the start): the registration alone stays on the
  // wrong level, the level check finds the right one.
  const auto   k = MakeRigidCase();
  const auto & scene = k.Scene;
  const auto & truth = k.Truth;
  const auto & us = k.US;
  const auto & corners = k.Corners;
  const double deg = itk::Math::pi / 180.0;
  // p_ct = truth(p_us) + 30 mm along y: the ultrasound's vertebra k meets the CT's vertebra k + 1.
  auto offLevel = itk::spinereg::MakeRigidTransform(k.C, 2.0 * deg, -2.0 * deg, 2.0 * deg, 2.0, 30.0 - 2.0, 1.5);
  auto init = itk::spinereg::ComposeRigid(offLevel, truth);
  itk::spinereg::UltrasoundRigidRegistrationOptions options;
  options.CheckNeighbouringLevels = false;
  const auto alone = itk::spinereg::RegisterUltrasoundRigid(scene.CT, us, Vec(0, 0, 1), scene.Labels, init, options);
  options.CheckNeighbouringLevels = true;
  const auto checked = itk::spinereg::RegisterUltrasoundRigid(scene.CT, us, Vec(0, 0, 1), scene.Labels, init, options);
  const double treAlone = itk::spinereg::ComputeTargetRegistrationError(alone.Transform, truth, corners);
  const double treChecked = itk::spinereg::ComputeTargetRegistrationError(checked.Transform, truth, corners);
  std::cout << "one vertebra off: TRE " << treAlone << " mm alone (" << alone.MetricFinal << "), " << treChecked
            << " mm with the level check (" << checked.MetricFinal << "), " << checked.StopReason << std::endl;
  EXPECT_GT(treAlone, 15.0);
  EXPECT_EQ(alone.LevelShift, 0);
  EXPECT_LT(treChecked, 3.0);
  EXPECT_EQ(checked.LevelShift, -1); // toward the lower labels
  EXPECT_LT(checked.MetricFinal, alone.MetricFinal);
  ExpectValidHistory(checked, options.ShrinkFactors.size());
}

TEST(UltrasoundRigidRegistration, CMAESWithMetricClonesOnAThreadPool)
{
  // Plumbing of the CMA-ES path (bounds, scales, one metric clone per thread):
  // on an ultrasound made by the simulation itself the optimum is the truth.
  auto      scene = MakeSpineScene();
  auto      grid = MakeUltrasoundGrid(60, 70, 50, 15, 15, 5);
  auto      identity = itk::Euler3DTransform<double>::New();
  auto      us = ExactUltrasound(scene.CT, grid, identity, Vec(0, 0, 1));
  PointType c;
  c[0] = 45;
  c[1] = 50;
  c[2] = 30;
  const double deg = itk::Math::pi / 180.0;
  auto         init = itk::spinereg::MakeRigidTransform(c, 2.0 * deg, -2.0 * deg, 1.5 * deg, 2.0, -1.5, 1.5);
  itk::spinereg::UltrasoundRigidRegistrationOptions options;
  options.Optimizer = itk::spinereg::UltrasoundRigidRegistrationOptions::OptimizerType::CMAES;
  options.ShrinkFactors = { 2 };
  options.EvaluationsPerLevel = { 400 };
  options.InitialTranslationRadius = 2.0;
  options.InitialRotationRadius = 0.03;
  options.PopulationPerLevel = { 0 }; // a local search from close by: the default population
  options.FirstLevelRuns = 1;
  options.CheckNeighbouringLevels = false; // one search's budget, asserted below
  options.MaximumNumberOfThreads = 2;
  // The ultrasound is the simulation's own image: the simulation's LC2 has its optimum at the truth.
  options.MeasurePerLevel = { itk::spinereg::UltrasoundRigidRegistrationOptions::MeasureType::Simulation };
  auto         result = itk::spinereg::RegisterUltrasoundRigid(scene.CT, us, Vec(0, 0, 1), scene.Labels, init, options);
  const auto   corners = itk::spinereg::BoxCorners(c - Vec(20, 30, 15), c + Vec(20, 30, 15));
  const double tre = itk::spinereg::ComputeTargetRegistrationError(result.Transform, identity, corners);
  std::cout << "CMA-ES: TRE " << tre << " mm, " << result.Evaluations << " evaluations, " << result.StopReason
            << std::endl;
  EXPECT_LT(tre, 1.0);
  EXPECT_LT(result.MetricFinal, result.MetricInitial);
  EXPECT_LE(result.Evaluations, 400u + 20u);
  ExpectValidHistory(result, 1);
  // The (1+1)-ES path records its iterations the same way.
  options.Optimizer = itk::spinereg::UltrasoundRigidRegistrationOptions::OptimizerType::OnePlusOne;
  options.IterationsPerLevel = { 60 };
  const auto es = itk::spinereg::RegisterUltrasoundRigid(scene.CT, us, Vec(0, 0, 1), scene.Labels, init, options);
  ExpectValidHistory(es, 1);
}

TEST(UltrasoundRigidRegistration, FieldOfViewMaskCentroidAndCrop)
{
  // Field of view = the non-zero voxels; the centroid is that of the mask in the world
  // (direction and origin honoured); the CT crop samples like the CT it came from.
  auto                               us = MakeImage<UltrasoundImageType>(20, 10, 8, 2.0, 0.0f);
  UltrasoundImageType::DirectionType D;
  D.Fill(0.0);
  D(0, 1) = 1.0;
  D(1, 0) = -1.0;
  D(2, 2) = 1.0;
  us->SetDirection(D);
  PointType o;
  o[0] = 10;
  o[1] = 60;
  o[2] = 5;
  us->SetOrigin(o);
  for (long k = 0; k < 8; ++k)
    for (long j = 0; j < 10; ++j)
      for (long i = 5; i < 15; ++i)
        us->SetPixel({ { i, j, k } }, 1.0f + i);
  auto   mask = itk::spinereg::MakeUltrasoundFieldOfViewMask(us);
  size_t inside = 0;
  for (size_t v = 0; v < 20 * 10 * 8; ++v)
    inside += mask->GetBufferPointer()[v];
  EXPECT_EQ(inside, 10u * 10u * 8u);
  EXPECT_EQ(mask->GetDirection(), D);
  const auto                      c = itk::spinereg::ComputeFieldOfViewCentroid(us, mask);
  PointType                       expected;
  itk::ContinuousIndex<double, 3> mid;
  mid[0] = 9.5; // i = 5..14
  mid[1] = 4.5;
  mid[2] = 3.5;
  us->TransformContinuousIndexToPhysicalPoint(mid, expected);
  for (unsigned d = 0; d < 3; ++d)
    EXPECT_NEAR(c[d], expected[d], 1e-9);
  auto blank = MakeImage<UltrasoundImageType>(4, 4, 4, 1.0, 0.0f);
  EXPECT_THROW(itk::spinereg::MakeUltrasoundFieldOfViewMask(blank), itk::ExceptionObject);

  auto       scene = MakeSpineScene();
  auto       t = itk::spinereg::MakeRigidTransform(c, 0.05, -0.03, 0.02, 20.0, -20.0, 25.0);
  auto       crop = itk::spinereg::CropCTToUltrasound(scene.CT, us, mask, t, 5.0);
  const auto full = scene.CT->GetLargestPossibleRegion().GetSize();
  const auto part = crop->GetLargestPossibleRegion().GetSize();
  EXPECT_LT(part[0] * part[1] * part[2], full[0] * full[1] * full[2]);
  // Same HU at the same physical points.
  for (long i = 0; i < static_cast<long>(part[0]); i += 3)
  {
    PointType p;
    crop->TransformIndexToPhysicalPoint({ { i, long(part[1] / 2), long(part[2] / 2) } }, p);
    const auto idx = scene.CT->TransformPhysicalPointToIndex(p);
    EXPECT_EQ(crop->GetPixel({ { i, long(part[1] / 2), long(part[2] / 2) } }), scene.CT->GetPixel(idx));
  }
  // The field of view's corners through the transform lie in the crop.
  PointType corner;
  us->TransformIndexToPhysicalPoint({ { 5, 0, 0 } }, corner);
  const auto q = t->TransformPoint(corner);
  EXPECT_TRUE(
    crop->GetLargestPossibleRegion().IsInside(crop->TransformPhysicalPointToContinuousIndex<double, double>(q)) ||
    !scene.CT->GetLargestPossibleRegion().IsInside(
      scene.CT->TransformPhysicalPointToContinuousIndex<double, double>(q)));
}

TEST(UltrasoundRigidRegistration, ShrinkCTByAveragingKeepsGeometry)
{
  // A CT linear in physical space (oblique direction, anisotropic spacing): the
  // mean of a linear function over a full block is its value at the block's
  // centre, so every full output voxel equals the function at its own centre.
  auto                     ct = MakeImage<CTImageType>(13, 10, 7, 1.0, 0.0f);
  CTImageType::SpacingType sp;
  sp[0] = 0.7;
  sp[1] = 0.9;
  sp[2] = 1.3;
  ct->SetSpacing(sp);
  PointType o;
  o[0] = -4.0;
  o[1] = 7.5;
  o[2] = 2.0;
  ct->SetOrigin(o);
  auto rot = itk::Euler3DTransform<double>::New();
  rot->SetRotation(0.3, -0.2, 0.5);
  ct->SetDirection(rot->GetMatrix());
  auto f = [](const PointType & p) { return 3.0 * p[0] - 2.0 * p[1] + 0.5 * p[2] + 10.0; };
  for (itk::ImageRegionIteratorWithIndex<CTImageType> it(ct, ct->GetLargestPossibleRegion()); !it.IsAtEnd(); ++it)
  {
    PointType p;
    ct->TransformIndexToPhysicalPoint(it.GetIndex(), p);
    it.Set(static_cast<float>(f(p)));
  }
  const std::array<unsigned, 3> factors{ { 3, 2, 1 } };
  auto                          small = itk::spinereg::ShrinkCTByAveraging(ct, factors);
  const auto                    size = small->GetLargestPossibleRegion().GetSize();
  EXPECT_EQ(size[0], 5u); // ceil(13 / 3)
  EXPECT_EQ(size[1], 5u);
  EXPECT_EQ(size[2], 7u);
  EXPECT_NEAR(small->GetSpacing()[0], 2.1, 1e-12);
  EXPECT_NEAR(small->GetSpacing()[1], 1.8, 1e-12);
  EXPECT_NEAR(small->GetSpacing()[2], 1.3, 1e-12);
  EXPECT_EQ(small->GetDirection(), ct->GetDirection());
  for (long k = 0; k < 7; ++k)
  {
    for (long j = 0; j < 5; ++j)
    {
      for (long i = 0; i < 4; ++i) // i = 4 is a partial block (voxel 12 only)
      {
        PointType p;
        small->TransformIndexToPhysicalPoint({ { i, j, k } }, p);
        EXPECT_NEAR(small->GetPixel({ { i, j, k } }), f(p), 1e-3) << i << " " << j << " " << k;
      }
      // The partial block averages what is there: input voxel (12, 2j..2j+1, k).
      const double partial = 0.5 * (ct->GetPixel({ { 12, 2 * j, k } }) + ct->GetPixel({ { 12, 2 * j + 1, k } }));
      EXPECT_NEAR(small->GetPixel({ { 4, j, k } }), partial, 1e-3);
    }
  }
  // Factors of 1: a copy.
  auto copy = itk::spinereg::ShrinkCTByAveraging(ct, { { 1, 1, 1 } });
  EXPECT_EQ(copy->GetOrigin(), ct->GetOrigin());
  EXPECT_EQ(copy->GetPixel({ { 5, 6, 3 } }), ct->GetPixel({ { 5, 6, 3 } }));
  EXPECT_THROW(itk::spinereg::ShrinkCTByAveraging(ct, { { 0, 1, 1 } }), itk::ExceptionObject);
  EXPECT_THROW(itk::spinereg::ShrinkCTByAveraging(nullptr, { { 1, 1, 1 } }), itk::ExceptionObject);
}

TEST(UltrasoundRigidRegistrationMethod, GivesTheFreeFunctionsResultWithEventsAndAbort)
{
  // The process object runs RegisterUltrasoundRigid() on its inputs: the same
  // transform bit for bit, an IterationEvent per progress report, the
  // progress 1 at the end; an observer's AbortGenerateDataOn() stops it.
  const auto   k = MakeRigidCase();
  const double deg = itk::Math::pi / 180.0;
  auto         init = itk::spinereg::ComposeRigid(
    k.Truth, itk::spinereg::MakeRigidTransform(k.C, 4.0 * deg, -3.0 * deg, 3.0 * deg, 4.0, -3.0, 3.0));
  itk::spinereg::UltrasoundRigidRegistrationOptions options;
  options.CheckNeighbouringLevels = false;
  options.FirstLevelRuns = 1;
  const auto reference =
    itk::spinereg::RegisterUltrasoundRigid(k.Scene.CT, k.US, Vec(0, 0, 1), k.Scene.Labels, init, options);

  auto method = itk::UltrasoundRigidRegistrationMethod::New();
  method->SetCT(k.Scene.CT);
  method->SetUltrasound(k.US);
  method->SetLabels(k.Scene.Labels);
  method->SetBeamDirection(Vec(0, 0, 1));
  method->SetInitialTransform(init);
  method->SetOptions(options);
  size_t iterations = 0;
  auto   count = itk::CStyleCommand::New();
  count->SetCallback([](itk::Object *, const itk::EventObject &, void * data) { ++*static_cast<size_t *>(data); });
  count->SetClientData(&iterations);
  method->AddObserver(itk::IterationEvent(), count);
  method->Update();
  ASSERT_NE(method->GetTransform(), nullptr);
  EXPECT_EQ(method->GetTransform()->GetParameters(), reference.Transform->GetParameters());
  EXPECT_EQ(method->GetTransform()->GetCenter(), reference.Transform->GetCenter());
  EXPECT_EQ(method->GetResult().Evaluations, reference.Evaluations);
  EXPECT_GT(iterations, 5u);
  EXPECT_EQ(method->GetProgress(), 1.0f);
  EXPECT_EQ(method->GetLastProgressReport().Stage.rfind("level ", 0), 0u) << method->GetLastProgressReport().Stage;

  auto aborting = itk::UltrasoundRigidRegistrationMethod::New();
  aborting->SetCT(k.Scene.CT);
  aborting->SetUltrasound(k.US);
  aborting->SetBeamDirection(Vec(0, 0, 1));
  aborting->SetInitialTransform(init);
  aborting->SetOptions(options);
  auto stop = itk::CStyleCommand::New();
  stop->SetCallback([](itk::Object * caller, const itk::EventObject &, void *) {
    static_cast<itk::ProcessObject *>(caller)->AbortGenerateDataOn();
  });
  aborting->AddObserver(itk::IterationEvent(), stop);
  EXPECT_THROW(aborting->Update(), itk::ProcessAborted);
  EXPECT_EQ(aborting->GetTransform(), nullptr);
  // Without an ultrasound: an ExceptionObject, not a crash.
  auto missing = itk::UltrasoundRigidRegistrationMethod::New();
  missing->SetCT(k.Scene.CT);
  EXPECT_THROW(missing->Update(), itk::ExceptionObject);
}
