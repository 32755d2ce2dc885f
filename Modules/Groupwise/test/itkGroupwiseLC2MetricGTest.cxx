/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkGroupwiseTestHelpers.h"

#include <utility>

using namespace groupwise_test;

namespace
{
/** Vertebra 21 (block 1) moved (parameters 1, 3 and 5 of its block set to
 * 0.04, 2 and -1.5) and the ultrasound of the CT composed that way (seed 4):
 * the true blocks and the ultrasound they explain. */
std::pair<Param::ParametersType, UltrasoundImageType::Pointer>
MoveVertebra21(const Scene & scene, const UltrasoundImageType * us)
{
  auto truth = IdentityBlocks(scene.Labels);
  auto q = truth->GetParameters();
  q[6 + 3] = 2.0;
  q[6 + 5] = -1.5;
  q[6 + 1] = 0.04;
  truth->SetParameters(q);
  auto moved = MakeGroupwiseMetric(scene, us, truth)->ComputeComposite();
  return { q, MakeUltrasound(moved, 4) };
}
} // namespace

TEST(GroupwiseLC2Metric, EqualBlocksGiveTheRigidLC2AndTheTrueBlocksWin)
{
  auto scene = MakeScene();
  auto us = MakeUltrasound(scene.CT);
  // With every block at the same pose (and soft tissue equal to the fill),
  // the recomposed CT is the CT: the value is that of the rigid LC2Metric.
  for (const auto & pose : { itk::spinereg::MakeRigidTransform(Pt(30, 30, 30), 0, 0, 0, 0, 0, 0),
                             itk::spinereg::MakeRigidTransform(Pt(30, 30, 30), 0.03, -0.02, 0.05, 1.5, -1.0, 2.0) })
  {
    auto p = Param::New();
    p->InitializeFromPose(itk::spinereg::ComputeLabelInfo(scene.Labels), pose);
    auto gw = MakeGroupwiseMetric(scene, us, p);
    auto rigid = MakeRigidLC2AtPose(scene, us, pose);
    rigid->Initialize();
    EXPECT_NEAR(gw->GetValue(), rigid->GetValue(), 2e-4);
    if (pose->GetParameters()[3] == 0.0)
    {
      EXPECT_LT(gw->GetValue(), -0.9);
    }
  }

  // An ultrasound of the spine with vertebra 21 moved: the true blocks score
  // better than the rigid pose, and BCLC2 = -LC2 + sigma E.
  auto [q, us2] = MoveVertebra21(scene, us);
  auto         p = IdentityBlocks(scene.Labels);
  auto         gw = MakeGroupwiseMetric(scene, us2, p);
  const double rigidValue = gw->GetValue();
  auto         qt = q;
  gw->SetParameters(qt);
  const double trueValue = gw->GetValue();
  EXPECT_LT(trueValue, rigidValue - 0.02);

  auto term = Term::New();
  term->SetParameterization(p);
  std::vector<PointType> centres;
  for (const auto & i : itk::spinereg::ComputeLabelInfo(scene.Labels))
  {
    centres.push_back(i.Centroid);
  }
  term->SetCenters(centres);
  auto bclc2 = itk::BCLC2Metric::New();
  bclc2->SetSimilarityMetric(gw);
  bclc2->SetConstraintTerm(term);
  bclc2->SetSigma(2.0);
  bclc2->Initialize();
  bclc2->SetParameters(qt);
  const double v = bclc2->GetValue();
  EXPECT_GT(bclc2->GetLastEnergy(), 0.0);
  EXPECT_NEAR(v, gw->GetValue() + 2.0 * term->GetValue(), 1e-12);
  EXPECT_NEAR(bclc2->GetLastLC2(), -gw->GetValue(), 1e-12);
  // A clone is independent and gives the same value.
  itk::BCLC2Metric::Pointer c = bclc2->Clone();
  c->GetSimilarityMetric()->SetMaximumNumberOfThreads(1);
  EXPECT_NEAR(c->GetValue(), v, 1e-9);
  auto zero = p->GetParameters();
  zero.Fill(0.0);
  c->SetParameters(zero);
  EXPECT_NEAR(bclc2->GetValue(), v, 1e-12);
  EXPECT_NEAR(c->GetValue(), rigidValue, 1e-9);
  // The two terms must share one parameterisation.
  auto other = itk::BCLC2Metric::New();
  auto term2 = Term::New();
  term2->SetParameterization(p->DeepCopy());
  term2->SetCenters(centres);
  other->SetSimilarityMetric(gw);
  other->SetConstraintTerm(term2);
  EXPECT_THROW(other->Initialize(), itk::ExceptionObject);
  other->SetConstraintTerm(term);
  other->SetSigma(-1.0);
  EXPECT_THROW(other->Initialize(), itk::ExceptionObject);
}

TEST(GroupwiseLC2Metric, PatchWiseLC2MatchesTheRigidPatchLC2AndTheTrueBlocksWin)
{
  auto scene = MakeScene();
  auto us = MakeUltrasound(scene.CT, 5);
  // Equal blocks at a pose: the patch-wise value is the rigid LC2Metric's patch-wise value.
  const auto pose = itk::spinereg::MakeRigidTransform(Pt(30, 30, 30), 0.03, -0.02, 0.05, 1.5, -1.0, 2.0);
  auto       p = Param::New();
  p->InitializeFromPose(itk::spinereg::ComputeLabelInfo(scene.Labels), pose);
  auto         gw = MakeGroupwiseMetric(scene, us, p);
  const double globalValue = gw->GetValue();
  gw->SetUsePatchLC2(true);
  gw->SetPatchRadius(2);
  gw->Initialize();
  const double patchValue = gw->GetValue();
  auto         rigid = MakeRigidLC2AtPose(scene, us, pose);
  rigid->SetUsePatchLC2(true);
  rigid->SetPatchRadius(2);
  rigid->Initialize();
  EXPECT_NEAR(patchValue, rigid->GetValue(), 5e-4);
  EXPECT_GT(std::abs(patchValue - globalValue), 1e-3); // the patch value is not the global one
  // One thread (a clone) gives the same value.
  itk::GroupwiseLC2Metric::Pointer c = gw->Clone();
  c->SetMaximumNumberOfThreads(1);
  EXPECT_DOUBLE_EQ(c->GetValue(), patchValue);

  // Vertebra 21 moved in the ultrasound: the true blocks win in patch mode too.
  auto [q, us2] = MoveVertebra21(scene, us);
  auto p2 = IdentityBlocks(scene.Labels);
  auto gw2 = MakeGroupwiseMetric(scene, us2, p2);
  gw2->SetUsePatchLC2(true);
  gw2->Initialize();
  const double rigidValue = gw2->GetValue();
  gw2->SetParameters(q);
  EXPECT_LT(gw2->GetValue(), rigidValue - 0.02);
}

TEST(GroupwiseLC2Metric, IntensityGradientPatchesMatchTheRigidMeasureAndTheTrueBlocksWin)
{
  auto scene = MakeScene();
  auto us = MakeUltrasound(scene.CT, 5);
  // Equal blocks at a pose, every patch: the rigid LC2Metric's intensity-gradient patch value.
  const auto pose = itk::spinereg::MakeRigidTransform(Pt(30, 30, 30), 0.03, -0.02, 0.05, 1.5, -1.0, 2.0);
  auto       p = Param::New();
  p->InitializeFromPose(itk::spinereg::ComputeLabelInfo(scene.Labels), pose);
  auto gw = MakeGroupwiseMetric(scene, us, p);
  gw->SetUseIntensityGradientPatchLC2(true);
  gw->SetPatchRadius(2);
  gw->SetPatchRegionMarginMM(0.0);
  gw->Initialize();
  const double patchValue = gw->GetValue();
  auto         rigid = MakeRigidLC2AtPose(scene, us, pose);
  rigid->SetUseIntensityGradientPatchLC2(true);
  rigid->SetPatchGradientFeatures(itk::spinereg::IntensityGradientPatchLC2::GradientFeatures::MagnitudeAndBeam);
  rigid->SetPatchRadius(2);
  rigid->Initialize();
  // The composite differs from a plain resampling only where no box reaches (fill value, no gradient).
  EXPECT_NEAR(patchValue, rigid->GetValue(), 0.02);
  EXPECT_LT(patchValue, -0.05);
  // One thread (a clone) gives the same value.
  itk::GroupwiseLC2Metric::Pointer c = gw->Clone();
  c->SetMaximumNumberOfThreads(1);
  EXPECT_DOUBLE_EQ(c->GetValue(), patchValue);
  // Restricted to the vertebrae's neighbourhood: fewer patches, another value.
  gw->SetPatchRegionMarginMM(2.0);
  gw->Initialize();
  const auto region = gw->GetValue();
  EXPECT_GT(std::abs(region - patchValue), 1e-4);

  // Vertebra 21 moved in the ultrasound: the true blocks win, with and without the restriction.
  auto [q, us2] = MoveVertebra21(scene, us);
  double gain[2] = { 0.0, 0.0 };
  for (int restricted = 0; restricted < 2; ++restricted)
  {
    auto p2 = IdentityBlocks(scene.Labels);
    auto gw2 = MakeGroupwiseMetric(scene, us2, p2);
    gw2->SetUseIntensityGradientPatchLC2(true);
    gw2->SetPatchRegionMarginMM(restricted ? 2.0 : 0.0);
    gw2->Initialize();
    const double rigidValue = gw2->GetValue();
    gw2->SetParameters(q);
    gain[restricted] = rigidValue - gw2->GetValue();
    EXPECT_GT(gain[restricted], 0.01) << (restricted ? "restricted" : "every patch");
  }
}

TEST(GroupwiseLC2Metric, OneVaryingBlockGivesTheWholeEvaluationsValueBitForBit)
{
  // The intensity-gradient patches (with the echo feature) and a soft-tissue
  // background: with VaryingBlock the evaluation composes that block onto
  // the others' composite and makes only the patches its box reaches; every
  // value must be the whole evaluation's, to the bit, also after another
  // block has moved (the others' composite made anew) and on a clone.
  auto       scene = MakeScene();
  auto       us = MakeUltrasound(scene.CT, 5);
  auto       moved = MoveVertebra21(scene, us);
  const auto background = itk::spinereg::MakeRigidTransform(Pt(30, 30, 30), 0, 0, 0, 0, 0, 0);
  auto       p = IdentityBlocks(scene.Labels);
  auto       make = [&]() {
    auto m = MakeGroupwiseMetric(scene, moved.second, p, background);
    m->SetUseIntensityGradientPatchLC2(true);
    m->SetPatchRadius(2);
    m->SetPatchEchoDepth(2.0);
    m->Initialize();
    return m;
  };
  auto whole = make();
  auto varying = make();
  varying->SetVaryingBlock(1);
  EXPECT_EQ(varying->GetVaryingBlock(), 1);
  itk::GroupwiseLC2Metric::Pointer single = varying->Clone();
  single->SetMaximumNumberOfThreads(1);
  EXPECT_EQ(single->GetVaryingBlock(), 1);
  std::mt19937                           rng(5);
  std::uniform_real_distribution<double> unit(-1.0, 1.0);
  const auto                             start = p->GetParameters();
  auto                                   x = start;
  std::vector<double>                    values;
  for (int k = 0; k < 10; ++k)
  {
    for (unsigned i = 6; i < 12; ++i)
    {
      x[i] = start[i] + (i < 9 ? 0.06 : 4.0) * unit(rng);
    }
    if (k == 5)
    {
      x[3] += 1.0; // block 0 moves: the others' composite is made anew
    }
    p->SetParameters(x);
    single->SetParameters(x); // a clone has its own blocks
    const double w = whole->GetValue();
    EXPECT_EQ(varying->GetValue(), w) << "pose " << k;
    EXPECT_EQ(single->GetValue(), w) << "pose " << k << ", one thread";
    values.push_back(w);
  }
  EXPECT_GT(*std::max_element(values.begin(), values.end()) - *std::min_element(values.begin(), values.end()), 1e-3)
    << "the poses must change the value";
  // The true pose of block 1 wins over the unmoved one on both paths.
  p->SetParameters(start);
  const double unmoved = varying->GetValue();
  EXPECT_EQ(unmoved, whole->GetValue());
  p->SetParameters(moved.first);
  EXPECT_EQ(varying->GetValue(), whole->GetValue());
  EXPECT_LT(varying->GetValue(), unmoved - 0.01);
  // Back to any block: the whole evaluation.
  varying->SetVaryingBlock(-1);
  EXPECT_EQ(varying->GetValue(), whole->GetValue());
}

TEST(IntensityGradientPatchLC2, RestrictPatchesKeepsThoseCentredInTheRegion)
{
  const long                 n[3] = { 12, 10, 8 };
  const size_t               nv = 12 * 10 * 8;
  std::vector<float>         u(nv);
  std::vector<unsigned char> mask(nv, 1);
  for (size_t v = 0; v < nv; ++v)
  {
    u[v] = static_cast<float>((v * 2654435761u) % 97);
  }
  const double                             g[9] = { 1, 0, 0, 0, 1, 0, 0, 0, 1 };
  itk::spinereg::IntensityGradientPatchLC2 m;
  m.Prepare(n, g, u, mask, 2, 2);
  const size_t               all = m.GetNumberOfPatches();
  std::vector<unsigned char> region(nv, 0);
  for (long i2 = 0; i2 < n[2]; ++i2)
    for (long i1 = 0; i1 < n[1]; ++i1)
      for (long i0 = 0; i0 < 6; ++i0) // the lower half along x: centres 0, 2, 4 of 0..10
        region[static_cast<size_t>(i0 + n[0] * (i1 + n[1] * i2))] = 1;
  auto         kept = m;
  const size_t half = kept.RestrictPatches(region);
  EXPECT_EQ(half, kept.GetNumberOfPatches());
  EXPECT_GT(half, 0u);
  EXPECT_LT(half, all);
  auto every = m;
  EXPECT_EQ(every.RestrictPatches(std::vector<unsigned char>(nv, 1)), all);
  // The complement keeps the others.
  std::vector<unsigned char> upper(nv);
  for (size_t v = 0; v < nv; ++v)
  {
    upper[v] = region[v] ? 0 : 1;
  }
  auto rest = m;
  EXPECT_EQ(rest.RestrictPatches(upper) + half, all);
  std::vector<unsigned char> none(nv, 0);
  EXPECT_THROW(kept.RestrictPatches(none), itk::ExceptionObject);
  EXPECT_THROW(kept.RestrictPatches(std::vector<unsigned char>(3, 1)), itk::ExceptionObject);
}
