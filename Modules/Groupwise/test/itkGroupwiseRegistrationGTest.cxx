/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkGroupwiseTestHelpers.h"

using namespace groupwise_test;

namespace
{
// The start of the short searches below: no rigid step, no soft-tissue
// background (this scene's ultrasound comes from the box compositing, whose
// soft tissue moves with each vertebra; the background is tested with the
// compositing filter and on the phantom), full resolution, 5 % overlap and
// two threads; each test sets the rest.
itk::spinereg::UltrasoundGroupwiseRegistrationOptions
ShortSearchOptions()
{
  itk::spinereg::UltrasoundGroupwiseRegistrationOptions o;
  o.RigidInitialization = false;
  o.SoftTissueBackground = false;
  o.ShrinkFactors = { 1 };
  o.MinimumOverlapFraction = 0.05;
  o.MaximumNumberOfThreads = 2;
  o.VertebraWisePerLevel = { false }; // the vertebra-wise search: VertebraWiseSearchRecoversTheOffsetOneVertebraAtATime
  return o;
}

// The smoothed two-vertebra scene, its true blocks (block 1 moved by the
// given parameter values, by index within the block) and the ultrasound of
// the CT composed at them.
struct OffsetBlockCase
{
  Scene                        scene;
  Param::Pointer               truth;
  UltrasoundImageType::Pointer us;
};
OffsetBlockCase
MakeOffsetBlockCase(const std::vector<std::pair<unsigned, double>> & block1Offsets)
{
  OffsetBlockCase c;
  c.scene = MakeScene();
  Smooth(c.scene.CT);
  c.truth = IdentityBlocks(c.scene.Labels);
  auto q = c.truth->GetParameters();
  for (const auto & o : block1Offsets)
  {
    q[6 + o.first] = o.second;
  }
  c.truth->SetParameters(q);
  c.us = MakeUltrasound(MakeGroupwiseMetric(c.scene, MakeUltrasound(c.scene.CT), c.truth)->ComputeComposite(), 9);
  return c;
}
} // namespace

TEST(GroupwiseRegistration, CouplingGelReplacesOnlyTheAirConnectedToTheBorder)
{
  // A body (40 HU) with an enclosed air pocket, air around it, on a rotated anisotropic grid.
  auto                                 ct = itk::spinereg::CTImageType::New();
  itk::spinereg::CTImageType::SizeType size{ { 12, 10, 8 } };
  ct->SetRegions(itk::spinereg::CTImageType::RegionType(size));
  itk::spinereg::CTImageType::SpacingType sp;
  sp[0] = 0.7;
  sp[1] = 1.1;
  sp[2] = 2.0;
  ct->SetSpacing(sp);
  itk::spinereg::CTImageType::PointType origin;
  origin[0] = -3.0;
  origin[1] = 5.0;
  origin[2] = 1.5;
  ct->SetOrigin(origin);
  itk::spinereg::CTImageType::DirectionType dir;
  dir.Fill(0.0);
  dir(0, 1) = 1.0;
  dir(1, 0) = -1.0;
  dir(2, 2) = 1.0;
  ct->SetDirection(dir);
  ct->Allocate();
  auto   inBody = [](long i, long j, long k) { return i >= 2 && i <= 9 && j >= 2 && j <= 7 && k >= 1 && k <= 6; };
  auto   inPocket = [](long i, long j, long k) { return i >= 4 && i <= 6 && j >= 4 && j <= 5 && k >= 3 && k <= 4; };
  size_t outside = 0;
  for (long k = 0; k < 8; ++k)
    for (long j = 0; j < 10; ++j)
      for (long i = 0; i < 12; ++i)
      {
        const bool body = inBody(i, j, k);
        outside += body ? 0 : 1;
        ct->SetPixel({ { i, j, k } }, body && !inPocket(i, j, k) ? 40.0f : -1000.0f);
      }
  itk::SizeValueType replaced = 0;
  auto               gel = itk::spinereg::ReplaceOutsideAirWithCouplingGel(ct, -500.0, 5.0, &replaced);
  EXPECT_EQ(replaced, outside);
  EXPECT_EQ(gel->GetOrigin(), ct->GetOrigin());
  EXPECT_EQ(gel->GetSpacing(), ct->GetSpacing());
  EXPECT_EQ(gel->GetDirection(), ct->GetDirection());
  for (long k = 0; k < 8; ++k)
    for (long j = 0; j < 10; ++j)
      for (long i = 0; i < 12; ++i)
      {
        const float expected = !inBody(i, j, k) ? 5.0f : (inPocket(i, j, k) ? -1000.0f : 40.0f);
        ASSERT_EQ(gel->GetPixel({ { i, j, k } }), expected) << i << " " << j << " " << k;
      }
  // The input is untouched; a channel from the pocket to the border lets the gel in.
  EXPECT_EQ(ct->GetPixel({ { 0, 0, 0 } }), -1000.0f);
  for (long i = 2; i <= 4; ++i)
  {
    ct->SetPixel({ { i, 4, 3 } }, -1000.0f);
  }
  gel = itk::spinereg::ReplaceOutsideAirWithCouplingGel(ct, -500.0, 5.0, &replaced);
  EXPECT_EQ(replaced, outside + 3 * 2 * 2 + 2);
  EXPECT_EQ(gel->GetPixel({ { 5, 4, 4 } }), 5.0f);
  EXPECT_THROW(itk::spinereg::ReplaceOutsideAirWithCouplingGel(nullptr), itk::ExceptionObject);
  EXPECT_THROW(itk::spinereg::ReplaceOutsideAirWithCouplingGel(ct, std::nan(""), 0.0), itk::ExceptionObject);
}

TEST(GroupwiseRegistration, DepthCheckMovesTheWholeSpineAlongTheBeam)
{
  // The ultrasound simulated from the CT itself (the truth: identity blocks); the start has the whole spine
  // 2.5 mm too deep along the beam (0, 0, 1): T(x) = x - 2.5 beam. The CMA-ES steps are far too small to move it
  // by millimetres, so only the depth check before the second level can.
  auto scene = MakeScene();
  Smooth(scene.CT);
  auto us = MakeUltrasound(scene.CT, 9);
  auto o = ShortSearchOptions();
  o.Sigma = 0.0;
  o.ShrinkFactors = { 1, 1 };
  o.EvaluationsPerLevel = { 24 };
  o.RunsPerLevel = { 1 };
  o.InitialSigmaMM = 0.001;
  o.InitialSigmaDegrees = 0.001;
  auto                                 init = RigidTransformType::New();
  RigidTransformType::OutputVectorType t;
  t[0] = 0.0;
  t[1] = 0.0;
  t[2] = -2.5;
  init->SetTranslation(t);
  auto run = [&]() {
    return itk::spinereg::RegisterUltrasoundGroupwise(scene.CT, us, Vec(0, 0, 1), scene.Labels, init, o);
  };
  const auto checked = run();
  const auto before = o.DepthCheckShiftsMM;
  o.DepthCheckShiftsMM.clear();
  const auto unchecked = run();
  EXPECT_DOUBLE_EQ(checked.DepthShiftMM, -2.5);
  EXPECT_DOUBLE_EQ(unchecked.DepthShiftMM, 0.0);
  for (unsigned b = 0; b < 2; ++b)
  {
    EXPECT_NEAR(checked.Vertebrae->GetTransform(b)->GetTranslation()[2], 0.0, 0.05) << b;
    EXPECT_NEAR(unchecked.Vertebrae->GetTransform(b)->GetTranslation()[2], -2.5, 0.05) << b;
  }
  EXPECT_LT(checked.MetricFinal, unchecked.MetricFinal - 0.05);
  // The check's evaluations (two per shift) count, before the second level's start entry.
  ASSERT_EQ(checked.HistoryLevelStarts.size(), 2u);
  ASSERT_EQ(unchecked.HistoryLevelStarts.size(), 2u);
  const auto gap = [](const itk::spinereg::UltrasoundGroupwiseRegistrationResult & r) {
    const size_t k = r.HistoryLevelStarts[1];
    return r.History[k].first - r.History[k - 1].first;
  };
  EXPECT_EQ(gap(checked), 2u * before.size());
  EXPECT_EQ(gap(unchecked), 0u);
  // Shifts must be finite and positive.
  for (const double bad : { 0.0, -1.0, std::nan("") })
  {
    o.DepthCheckShiftsMM = { 1.0, bad };
    EXPECT_THROW(run(), itk::ExceptionObject) << bad;
  }
}

TEST(GroupwiseRegistration, KeepsAtTheRigidPoseWhatScoresNoBetter)
{
  // Only vertebra 21 moved in the ultrasound; a short search from the rigid
  // (identity) pose moves both blocks. The check puts a block back exactly at
  // its start when that scores at least as well, never raises -BCLC2, and
  // costs one evaluation plus one per moved block.
  auto scene = MakeScene();
  Smooth(scene.CT);
  auto truth = IdentityBlocks(scene.Labels);
  auto q = truth->GetParameters();
  q[6 + 3] = 1.5;
  q[6 + 5] = -2.0;
  truth->SetParameters(q);
  auto us = MakeUltrasound(MakeGroupwiseMetric(scene, MakeUltrasound(scene.CT), truth)->ComputeComposite(), 9);
  auto o = ShortSearchOptions();
  o.Sigma = 0.5;
  o.SigmaScalePerLevel = { 1.0 };
  o.EvaluationsPerLevel = { 120 };
  o.InitialSigmaMM = 1.5;
  o.InitialSigmaDegrees = 1.5;
  o.DepthCheckShiftsMM.clear();
  o.Seed = 5;
  o.KeepUnsupportedVertebraeAtRigid = false;
  const auto off = itk::spinereg::RegisterUltrasoundGroupwise(scene.CT, us, Vec(0, 0, 1), scene.Labels, nullptr, o);
  o.KeepUnsupportedVertebraeAtRigid = true;
  const auto on = itk::spinereg::RegisterUltrasoundGroupwise(scene.CT, us, Vec(0, 0, 1), scene.Labels, nullptr, o);
  EXPECT_TRUE(off.VertebraeKeptAtRigid.empty());
  EXPECT_LE(on.MetricFinal, off.MetricFinal + 1e-12);
  unsigned moved = 0;
  for (unsigned b = 0; b < 2; ++b)
  {
    bool differs = false;
    for (unsigned k = 0; k < 6; ++k)
    {
      differs = differs || off.Vertebrae->GetParameters()[6 * b + k] != 0.0;
    }
    moved += differs ? 1 : 0;
    const int  label = on.Vertebrae->GetLabel(b);
    const bool kept =
      std::find(on.VertebraeKeptAtRigid.begin(), on.VertebraeKeptAtRigid.end(), label) != on.VertebraeKeptAtRigid.end();
    for (unsigned k = 0; k < 6; ++k)
    {
      EXPECT_DOUBLE_EQ(on.Vertebrae->GetParameters()[6 * b + k],
                       kept ? 0.0 : off.Vertebrae->GetParameters()[6 * b + k]);
    }
  }
  EXPECT_EQ(on.Evaluations, off.Evaluations + 1 + moved);
  EXPECT_EQ(on.History.back().first, on.Evaluations);
  EXPECT_NEAR(on.History.back().second, on.MetricFinal, 1e-12);
  // Vertebra 21 (moved in the ultrasound) keeps its groupwise pose.
  EXPECT_EQ(std::count(on.VertebraeKeptAtRigid.begin(), on.VertebraeKeptAtRigid.end(), 21), 0);
}

TEST(GroupwiseRegistration, RecoversAPerVertebraOffsetDeterministically)
{
  const auto   c = MakeOffsetBlockCase({ { 3, 1.5 }, { 5, -2.0 }, { 0, 0.03 } });
  const auto & scene = c.scene;
  const auto & truth = c.truth;
  const auto & us = c.us;
  auto         o = ShortSearchOptions();
  o.Sigma = 0.0;
  o.EvaluationsPerLevel = { 600 };
  o.InitialSigmaMM = 0.7;
  o.InitialSigmaDegrees = 0.7;
  o.Seed = 3;
  o.RunsPerLevel = { 1 };       // two runs per level: below
  o.DepthCheckShiftsMM.clear(); // tested below (DepthCheckMovesTheWholeSpineAlongTheBeam)
  o.SigmaScalePerLevel = { 1.0 };
  o.KeepUnsupportedVertebraeAtRigid = false; // tested below (KeepsAtTheRigidPoseWhatScoresNoBetter)
  auto run = [&](unsigned threads) {
    o.MaximumNumberOfThreads = threads;
    return itk::spinereg::RegisterUltrasoundGroupwise(scene.CT, us, Vec(0, 0, 1), scene.Labels, nullptr, o);
  };
  const auto r = run(2);
  ASSERT_EQ(r.Vertebrae->GetNumberOfBlocks(), 2u);
  EXPECT_LT(r.MetricFinal, r.MetricInitial - 0.02);
  const auto & infos = itk::spinereg::ComputeLabelInfo(scene.Labels);
  for (unsigned b = 0; b < 2; ++b)
  {
    const double tre = itk::spinereg::ComputeTargetRegistrationError(
      r.Vertebrae->GetTransform(b), truth->GetTransform(b), infos[b].Corners);
    EXPECT_LT(tre, 0.6) << "block " << b;
  }
  // History: one level; starts at the initial value, non-increasing, ends at
  // the final metric after all the evaluations.
  ASSERT_GE(r.History.size(), 3u);
  EXPECT_EQ(r.History.front().first, 0u);
  EXPECT_NEAR(r.History.front().second, r.MetricInitial, 1e-9);
  for (size_t k = 1; k < r.History.size(); ++k)
  {
    EXPECT_GT(r.History[k].first, r.History[k - 1].first) << k;
    EXPECT_LE(r.History[k].second, r.History[k - 1].second) << k;
  }
  EXPECT_EQ(r.History.back().first, r.Evaluations);
  EXPECT_NEAR(r.History.back().second, r.MetricFinal, 1e-9);
  EXPECT_EQ(r.HistoryLevelStarts, std::vector<size_t>{ 0 });
  // Three levels: one start entry per level, non-increasing within each
  // level (over the first level's two runs too); two runs on the first level,
  // one on each of the others (the last RunsPerLevel and EvaluationsPerLevel
  // values repeat).
  o.ShrinkFactors = { 2, 1, 1 };
  o.EvaluationsPerLevel = { 60, 40 };
  o.RunsPerLevel = { 2, 1 };
  const auto r2 = run(2);
  o.RunsPerLevel = { 1 };
  EXPECT_NE(r2.StopReason.find("groupwise level 0 (shrink 2) run 1: "), std::string::npos) << r2.StopReason;
  EXPECT_NE(r2.StopReason.find("groupwise level 2 (shrink 1): "), std::string::npos) << r2.StopReason;
  EXPECT_EQ(r2.StopReason.find("level 1 (shrink 1) run"), std::string::npos) << r2.StopReason;
  EXPECT_EQ(r2.StopReason.find("level 2 (shrink 1) run"), std::string::npos) << r2.StopReason;
  EXPECT_LE(r2.Evaluations, 2u * 60u + 2u * 40u);
  std::vector<size_t> levelStarts{ 0 };
  for (size_t k = 1; k < r2.History.size(); ++k)
  {
    EXPECT_GE(r2.History[k].first, r2.History[k - 1].first) << k;
    if (r2.History[k].first == r2.History[k - 1].first)
    {
      levelStarts.push_back(k);
    }
    else
    {
      EXPECT_LE(r2.History[k].second, r2.History[k - 1].second) << k;
    }
  }
  ASSERT_EQ(levelStarts.size(), 3u);
  EXPECT_GT(levelStarts[1], 1u);
  EXPECT_EQ(r2.HistoryLevelStarts, levelStarts);
  EXPECT_EQ(r2.History.back().first, r2.Evaluations);
  EXPECT_NEAR(r2.History.back().second, r2.MetricFinal, 1e-9);
  // The same result with one and with three threads (a shorter run).
  o.ShrinkFactors = { 1 };
  o.EvaluationsPerLevel = { 100 };
  const auto r1 = run(1);
  const auto r3 = run(3);
  EXPECT_EQ(r1.Evaluations, r3.Evaluations);
  for (unsigned i = 0; i < 12; ++i)
  {
    EXPECT_DOUBLE_EQ(r1.Vertebrae->GetParameters()[i], r3.Vertebrae->GetParameters()[i]);
  }
  // Two runs per level: the first is the one-run registration, the second a
  // one-run registration with the second run's seed; the level keeps the
  // better result and counts both runs' evaluations; the history stays
  // non-increasing across the runs.
  o.RunsPerLevel = { 2 };
  const auto twoRuns = run(2);
  o.RunsPerLevel = { 1 };
  o.Seed += 104729u;
  const auto second = run(2);
  o.Seed -= 104729u;
  ASSERT_NE(r1.MetricFinal, second.MetricFinal);
  EXPECT_DOUBLE_EQ(twoRuns.MetricFinal, std::min(r1.MetricFinal, second.MetricFinal));
  const auto & winner = r1.MetricFinal < second.MetricFinal ? r1 : second;
  for (unsigned i = 0; i < 12; ++i)
  {
    EXPECT_DOUBLE_EQ(twoRuns.Vertebrae->GetParameters()[i], winner.Vertebrae->GetParameters()[i]);
  }
  EXPECT_EQ(twoRuns.Evaluations, r1.Evaluations + second.Evaluations);
  for (size_t k = 1; k < twoRuns.History.size(); ++k)
  {
    EXPECT_GT(twoRuns.History[k].first, twoRuns.History[k - 1].first) << k;
    EXPECT_LE(twoRuns.History[k].second, twoRuns.History[k - 1].second) << k;
  }
  EXPECT_EQ(twoRuns.History.back().first, twoRuns.Evaluations);
  EXPECT_NEAR(twoRuns.History.back().second, twoRuns.MetricFinal, 1e-9);
  EXPECT_NE(twoRuns.StopReason.find("run 1"), std::string::npos) << twoRuns.StopReason;
  // Bad input: no labels; a rest shape that misses a vertebra, or names one too many.
  EXPECT_THROW(itk::spinereg::RegisterUltrasoundGroupwise(scene.CT, us, Vec(0, 0, 1), nullptr, nullptr, o),
               itk::ExceptionObject);
  auto bad = o;
  bad.RestShape[infos.front().Label] = RigidTransformType::New();
  EXPECT_THROW(itk::spinereg::RegisterUltrasoundGroupwise(scene.CT, us, Vec(0, 0, 1), scene.Labels, nullptr, bad),
               itk::ExceptionObject);
  for (const auto & info : infos)
  {
    bad.RestShape[info.Label] = RigidTransformType::New();
  }
  bad.RestShape[infos.back().Label + 1] = RigidTransformType::New();
  EXPECT_THROW(itk::spinereg::RegisterUltrasoundGroupwise(scene.CT, us, Vec(0, 0, 1), scene.Labels, nullptr, bad),
               itk::ExceptionObject);
}

TEST(GroupwiseRegistration, VertebraWiseSearchRecoversTheOffsetOneVertebraAtATime)
{
  // Block 1 offset by 2.7 mm / 2.3 deg: each vertebra searched alone (its 6
  // parameters, the other held) finds its pose.
  const auto   c = MakeOffsetBlockCase({ { 3, 2.5 }, { 4, -1.0 }, { 1, 0.04 } });
  const auto & scene = c.scene;
  const auto & truth = c.truth;
  const auto & us = c.us;
  auto         o = ShortSearchOptions();
  o.Sigma = 0.0;
  o.VertebraWisePerLevel = { true };
  o.EvaluationsPerLevel = { 300 };
  o.InitialSigmaMM = 1.0;
  o.InitialSigmaDegrees = 1.0;
  o.Seed = 5;
  o.DepthCheckShiftsMM.clear();
  o.SigmaScalePerLevel = { 1.0 };
  o.KeepUnsupportedVertebraeAtRigid = false;
  auto run = [&](unsigned threads) {
    o.MaximumNumberOfThreads = threads;
    return itk::spinereg::RegisterUltrasoundGroupwise(scene.CT, us, Vec(0, 0, 1), scene.Labels, nullptr, o);
  };
  const auto   r = run(2);
  const auto & infos = itk::spinereg::ComputeLabelInfo(scene.Labels);
  ASSERT_EQ(r.Vertebrae->GetNumberOfBlocks(), 2u);
  for (unsigned b = 0; b < 2; ++b)
  {
    const double tre = itk::spinereg::ComputeTargetRegistrationError(
      r.Vertebrae->GetTransform(b), truth->GetTransform(b), infos[b].Corners);
    EXPECT_LT(tre, 0.6) << "block " << b;
    // One search per vertebra, named in the stop reasons, with its own budget.
    const std::string name = itk::spinereg::VertebraName(r.Vertebrae->GetLabel(b));
    EXPECT_NE(r.StopReason.find("groupwise level 0 (shrink 1) " + name + ": "), std::string::npos) << r.StopReason;
  }
  EXPECT_LE(r.Evaluations, 2u * 300u + 1u); // and block 0 tried once at block 1's pose (ChainedStarts)
  EXPECT_GT(r.Evaluations, 300u);
  // The history stays non-increasing from one vertebra's search to the next.
  for (size_t k = 1; k < r.History.size(); ++k)
  {
    EXPECT_GT(r.History[k].first, r.History[k - 1].first) << k;
    EXPECT_LE(r.History[k].second, r.History[k - 1].second) << k;
  }
  EXPECT_EQ(r.History.back().first, r.Evaluations);
  EXPECT_NEAR(r.History.back().second, r.MetricFinal, 1e-9);
  // The same result on one and on three threads.
  o.EvaluationsPerLevel = { 80 };
  const auto r1 = run(1);
  const auto r3 = run(3);
  EXPECT_EQ(r1.Evaluations, r3.Evaluations);
  for (unsigned i = 0; i < 12; ++i)
  {
    EXPECT_DOUBLE_EQ(r1.Vertebrae->GetParameters()[i], r3.Vertebrae->GetParameters()[i]);
  }
}

TEST(GroupwiseRegistration, ChainedStartCarriesAVertebraWithItsNeighbour)
{
  // Both vertebrae moved together (block 0 with block 1's motion, 3 mm and
  // 4 deg about block 1's centre: as a spine bent at the joint beyond them): the
  // vertebra-wise level searches block 1 (the middle one) first; block 0,
  // tried at block 1's result, starts there (VertebraeChained) and ends near
  // its pose on a budget too small to get there from the rigid pose.
  auto c = MakeOffsetBlockCase({ { 3, 3.0 }, { 0, 0.07 } });
  auto q = c.truth->GetParameters();
  auto attached = itk::spinereg::ToRigidTransform(c.truth->GetTransform(1), c.truth->GetTransform(0)->GetCenter());
  for (unsigned k = 0; k < 6; ++k)
  {
    q[k] = attached->GetParameters()[k];
  }
  c.truth->SetParameters(q);
  c.us = MakeUltrasound(MakeGroupwiseMetric(c.scene, MakeUltrasound(c.scene.CT), c.truth)->ComputeComposite(), 9);
  auto o = ShortSearchOptions();
  o.Sigma = 0.0;
  o.VertebraWisePerLevel = { true };
  o.EvaluationsPerLevel = { 150 };
  o.InitialSigmaMM = 0.5;
  o.InitialSigmaDegrees = 0.5;
  o.Seed = 5;
  o.DepthCheckShiftsMM.clear();
  o.KeepUnsupportedVertebraeAtRigid = false;
  const auto & infos = itk::spinereg::ComputeLabelInfo(c.scene.Labels);
  auto         tre = [&](const itk::spinereg::UltrasoundGroupwiseRegistrationResult & r, unsigned b) {
    return itk::spinereg::ComputeTargetRegistrationError(
      r.Vertebrae->GetTransform(b), c.truth->GetTransform(b), infos[b].Corners);
  };
  const auto chained =
    itk::spinereg::RegisterUltrasoundGroupwise(c.scene.CT, c.us, Vec(0, 0, 1), c.scene.Labels, nullptr, o);
  o.ChainedStarts = false;
  const auto alone =
    itk::spinereg::RegisterUltrasoundGroupwise(c.scene.CT, c.us, Vec(0, 0, 1), c.scene.Labels, nullptr, o);
  std::cout << "block 0 TRE: chained " << tre(chained, 0) << " mm, from the rigid pose " << tre(alone, 0)
            << " mm; block 1: " << tre(chained, 1) << " / " << tre(alone, 1) << " mm" << std::endl;
  EXPECT_EQ(chained.VertebraeChained, std::vector<int>{ chained.Vertebrae->GetLabel(0) });
  EXPECT_TRUE(alone.VertebraeChained.empty());
  EXPECT_LT(tre(chained, 0), 0.5);
  EXPECT_GT(tre(alone, 0), 1.5 * tre(chained, 0)); // 0.85 against 0.33 mm
  EXPECT_LE(chained.MetricFinal, alone.MetricFinal);
  // History: the chained start is an entry of its own, one evaluation after
  // the middle vertebra's search ended (a generation costs several), and the
  // level's best values never rise.
  auto singleStep = [](const itk::spinereg::UltrasoundGroupwiseRegistrationResult & r) {
    unsigned n = 0;
    for (size_t k = r.HistoryLevelStarts.back() + 1; k < r.History.size(); ++k)
    {
      EXPECT_LE(r.History[k].second, r.History[k - 1].second);
      n += r.History[k].first == r.History[k - 1].first + 1 && r.History[k].second < r.History[k - 1].second;
    }
    return n;
  };
  EXPECT_EQ(singleStep(chained), 1u);
  EXPECT_EQ(singleStep(alone), 0u);
}

TEST(GroupwiseRegistration, ShrinkFactorsForSpacingRoundTheGridSpacingToTheUltrasound)
{
  using itk::spinereg::ShrinkFactorsForSpacing;
  auto                                         us = itk::spinereg::UltrasoundImageType::New();
  itk::spinereg::UltrasoundImageType::SizeType size;
  size.Fill(4);
  us->SetRegions(size);
  itk::spinereg::UltrasoundImageType::SpacingType sp;
  sp[0] = 0.8;
  sp[1] = 0.9;
  sp[2] = 1.2;
  us->SetSpacing(sp);
  // The smallest spacing decides: the full phantom's 0.8 mm gives RegisterUltrasoundRigid's {4, 2}.
  EXPECT_EQ(ShrinkFactorsForSpacing({ 3.2, 1.6 }, us), (std::vector<unsigned int>{ 4, 2 }));
  sp.Fill(1.6);
  us->SetSpacing(sp);
  EXPECT_EQ(ShrinkFactorsForSpacing({ 3.2, 1.6 }, us), (std::vector<unsigned int>{ 2, 1 }));
  // Rounded, never below 1.
  EXPECT_EQ(ShrinkFactorsForSpacing({ 4.1, 0.5 }, us), (std::vector<unsigned int>{ 3, 1 }));
  EXPECT_THROW(ShrinkFactorsForSpacing({}, us), itk::ExceptionObject);
  EXPECT_THROW(ShrinkFactorsForSpacing({ 1.6, -1.0 }, us), itk::ExceptionObject);
  EXPECT_THROW(ShrinkFactorsForSpacing({ 1.6 }, nullptr), itk::ExceptionObject);
}
