/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkSpinePhantomGenerator.h"
#include "itkSpineRegLabelUtilities.h"
#include "itkSpineRegRigidPose.h"

#include "itkImageRegionConstIteratorWithIndex.h"

#include <gtest/gtest.h>

#include <cmath>
#include <map>
#include <set>

using itk::SpinePhantomGenerator;
using Tissue = SpinePhantomGenerator::Tissue;
using namespace itk::spinereg;

namespace
{
SpinePhantomGenerator::Pointer
SmallPhantom(double curvature = 20.0, double noise = 0.0, unsigned seed = 1, unsigned threads = 0)
{
  auto g = SpinePhantomGenerator::New();
  g->SetPreset(SpinePhantomGenerator::SizePreset::Small);
  g->SetCurvatureDegrees(curvature);
  g->SetNoiseSigmaHU(noise);
  g->SetSeed(seed);
  g->SetNumberOfWorkUnits(threads);
  g->Update();
  return g;
}

CaseTruth
IdentityTruth(const itk::Point<double, 3> & centre)
{
  CaseTruth t;
  t.Global = MakeRigidTransform(centre, 0, 0, 0, 0, 0, 0);
  return t;
}

// Angle (radians) in the y-z plane of the major principal axis of one label.
double
SagittalAxisAngle(const LabelImageType * labels, int label)
{
  double                                                 n = 0, my = 0, mz = 0, syy = 0, szz = 0, syz = 0;
  itk::ImageRegionConstIteratorWithIndex<LabelImageType> it(labels, labels->GetLargestPossibleRegion());
  for (; !it.IsAtEnd(); ++it)
  {
    if (it.Get() != label)
    {
      continue;
    }
    itk::Point<double, 3> p;
    labels->TransformIndexToPhysicalPoint(it.GetIndex(), p);
    n += 1;
    my += p[1];
    mz += p[2];
    syy += p[1] * p[1];
    szz += p[2] * p[2];
    syz += p[1] * p[2];
  }
  my /= n;
  mz /= n;
  syy = syy / n - my * my;
  szz = szz / n - mz * mz;
  syz = syz / n - my * mz;
  return 0.5 * std::atan2(2.0 * syz, syy - szz);
}
} // namespace

TEST(SpinePhantomGenerator, LabelValuesAndCountsPerLevel)
{
  auto g = SmallPhantom();
  EXPECT_EQ(g->GetCT()->GetSpacing()[0], 2.0);
  const auto size = g->GetCT()->GetLargestPossibleRegion().GetSize();
  for (unsigned d = 0; d < 3; ++d)
  {
    EXPECT_GT(size[d], 20u);
    EXPECT_LT(size[d], 130u);
  }
  const auto info = ComputeLabelInfo(g->GetLabels());
  ASSERT_EQ(info.size(), 5u);
  const auto centres = g->GetVertebraCenters();
  for (unsigned k = 0; k < 5; ++k)
  {
    EXPECT_EQ(info[k].Label, 20 + static_cast<int>(k));
    // A lumbar vertebra's bone is ~35-60 cm^3: 4000-8000 voxels of 8 mm^3.
    EXPECT_GT(info[k].NumberOfVoxels, 3500u) << info[k].Label;
    EXPECT_LT(info[k].NumberOfVoxels, 9000u) << info[k].Label;
    // The centroid lies behind the body centre (posterior elements), in the midline.
    const auto c = centres.at(info[k].Label);
    EXPECT_NEAR(info[k].Centroid[0], c[0], 1.0);
    EXPECT_GT(info[k].Centroid[1] - c[1], 2.0);
    EXPECT_LT(info[k].Centroid[1] - c[1], 20.0);
    // Body extents: width of ~40-50 mm plus transverse processes of 70-100 mm span.
    const double span = (info[k].UpperIndex[0] - info[k].LowerIndex[0] + 1) * 2.0;
    EXPECT_GT(span, 68.0);
    EXPECT_LT(span, 105.0);
  }
  // Lower levels are bigger.
  EXPECT_LT(info[0].NumberOfVoxels, info[4].NumberOfVoxels);
  // Neighbouring centres are one body height plus one disc apart (~33-38 mm).
  for (int l = 20; l < 24; ++l)
  {
    const double d = centres.at(l).EuclideanDistanceTo(centres.at(l + 1));
    EXPECT_GT(d, 32.0);
    EXPECT_LT(d, 39.0);
  }

  auto sub = SpinePhantomGenerator::New();
  sub->SetPreset(SpinePhantomGenerator::SizePreset::Small);
  sub->SetLevels("L2-L4");
  sub->Update();
  const auto subInfo = ComputeLabelInfo(sub->GetLabels());
  ASSERT_EQ(subInfo.size(), 3u);
  EXPECT_EQ(subInfo[0].Label, 21);
  EXPECT_EQ(subInfo[2].Label, 23);
  EXPECT_EQ(sub->GetVertebraLabels(), (std::vector<int>{ 21, 22, 23 }));
}

TEST(SpinePhantomGenerator, TissueMapAndHURanges)
{
  auto                  g = SmallPhantom(20.0, 0.0);
  const auto            ct = g->GetCT();
  itk::Point<double, 3> zero;
  zero.Fill(0.0);
  LabelImageType::Pointer labels;
  auto                    tissue = g->GenerateTissueMap(ct, IdentityTruth(zero), &labels);
  // The tissue map on the CT grid with an identity pose is the CT's own classification.
  const float *         hu = ct->GetBufferPointer();
  const unsigned char * tb = tissue->GetBufferPointer();
  const unsigned char * lb = labels->GetBufferPointer();
  const unsigned char * cl = g->GetLabels()->GetBufferPointer();
  const auto            n = ct->GetBufferedRegion().GetNumberOfPixels();
  std::map<int, size_t> count;
  for (size_t i = 0; i < n; ++i)
  {
    const auto t = static_cast<Tissue>(tb[i]);
    ASSERT_EQ(hu[i], static_cast<float>(SpinePhantomGenerator::GetNominalHU(t))) << i;
    ASSERT_EQ(lb[i], cl[i]) << i;
    // The label covers exactly the bone.
    const bool isBone = t == Tissue::CorticalBone || t == Tissue::CancellousBone;
    ASSERT_EQ(isBone, cl[i] != 0) << i;
    ++count[tb[i]];
  }
  // Every tissue class appears in the small phantom.
  for (unsigned t = 0; t < SpinePhantomGenerator::NumberOfTissues; ++t)
  {
    EXPECT_GT(count[t], 20u) << SpinePhantomGenerator::GetTissueName(static_cast<Tissue>(t));
  }
  auto H = [](Tissue t) { return SpinePhantomGenerator::GetNominalHU(t); };
  EXPECT_GT(H(Tissue::CorticalBone), H(Tissue::CancellousBone));
  EXPECT_GE(H(Tissue::CorticalBone), 1000.0);
  EXPECT_LE(H(Tissue::CorticalBone), 1400.0);
  EXPECT_GE(H(Tissue::CancellousBone), 200.0);
  EXPECT_LE(H(Tissue::CancellousBone), 300.0);
  EXPECT_GT(H(Tissue::CancellousBone), H(Tissue::DiscAnnulus));
  EXPECT_GT(H(Tissue::DiscNucleus), H(Tissue::Muscle));
  EXPECT_GT(H(Tissue::Muscle), H(Tissue::Fat));
  EXPECT_GT(H(Tissue::Fat), H(Tissue::Air));
  EXPECT_EQ(H(Tissue::Air), -1000.0);

  // With noise: per-tissue mean unchanged (within a few HU), std = sigma.
  auto                  noisy = SmallPhantom(20.0, 15.0, 7);
  const float *         nh = noisy->GetCT()->GetBufferPointer();
  std::map<int, double> sum, sum2;
  for (size_t i = 0; i < n; ++i)
  {
    const double r = nh[i] - hu[i];
    sum[tb[i]] += r;
    sum2[tb[i]] += r * r;
  }
  for (const auto t : { Tissue::Air, Tissue::Muscle, Tissue::Fat, Tissue::CancellousBone })
  {
    const auto   k = static_cast<int>(t);
    const double mean = sum[k] / count[k];
    const double sd = std::sqrt(sum2[k] / count[k] - mean * mean);
    EXPECT_NEAR(mean, 0.0, 3.0) << SpinePhantomGenerator::GetTissueName(t);
    EXPECT_NEAR(sd, 15.0, 1.5) << SpinePhantomGenerator::GetTissueName(t);
  }
}

TEST(SpinePhantomGenerator, CurvatureRotatesNeighboursByRequestedAngle)
{
  const double curvature = 24.0; // 6 degrees per joint over L1-L5
  auto         straight = SmallPhantom(0.0);
  auto         curved = SmallPhantom(curvature);
  // Poses: neighbours differ by a rotation of curvature / 4 about the x axis.
  for (int l = 20; l < 24; ++l)
  {
    auto         a = curved->GetVertebraTransform(l);
    auto         b = curved->GetVertebraTransform(l + 1);
    const auto   R = a->GetMatrix().GetTranspose() * b->GetMatrix().GetVnlMatrix();
    const double angle = std::atan2(R(2, 1), R(1, 1)) * 180.0 / M_PI;
    EXPECT_NEAR(angle, curvature / 4.0, 1e-9);
    EXPECT_NEAR(R(0, 0), 1.0, 1e-12);
    auto s = straight->GetVertebraTransform(l);
    EXPECT_NEAR(s->GetMatrix()(1, 1), 1.0, 1e-12);
  }
  // The same, measured on the label maps: each vertebra's sagittal principal
  // axis turns by theta_k = C (k / 4 - 1/2) relative to the straight spine.
  std::vector<double> turn;
  for (int l = 20; l <= 24; ++l)
  {
    turn.push_back((SagittalAxisAngle(curved->GetLabels(), l) - SagittalAxisAngle(straight->GetLabels(), l)) * 180.0 /
                   M_PI);
  }
  for (unsigned k = 0; k + 1 < turn.size(); ++k)
  {
    EXPECT_NEAR(turn[k + 1] - turn[k], curvature / 4.0, 1.5) << k;
  }
  EXPECT_NEAR(turn[4] - turn[0], curvature, 2.0);
  // Lordosis: the middle of the curve is anterior (-y) of its ends.
  const auto c = curved->GetVertebraCenters();
  EXPECT_LT(c.at(22)[1], c.at(20)[1] - 2.0);
  EXPECT_LT(c.at(22)[1], c.at(24)[1] - 2.0);
}

TEST(SpinePhantomGenerator, DeterministicForSeedAndThreads)
{
  auto       a = SmallPhantom(20.0, 15.0, 3, 1);
  auto       b = SmallPhantom(20.0, 15.0, 3, 2);
  auto       c = SmallPhantom(20.0, 15.0, 4, 2);
  const auto n = a->GetCT()->GetBufferedRegion().GetNumberOfPixels();
  size_t     differ = 0;
  for (size_t i = 0; i < n; ++i)
  {
    ASSERT_EQ(a->GetCT()->GetBufferPointer()[i], b->GetCT()->GetBufferPointer()[i]) << i;
    ASSERT_EQ(a->GetLabels()->GetBufferPointer()[i], c->GetLabels()->GetBufferPointer()[i]) << i;
    differ += a->GetCT()->GetBufferPointer()[i] != c->GetCT()->GetBufferPointer()[i];
  }
  EXPECT_GT(differ, n * 9 / 10);
}

TEST(SpinePhantomGenerator, HonoursDirection)
{
  auto reference = SmallPhantom(20.0);
  auto rotated = SpinePhantomGenerator::New();
  rotated->SetPreset(SpinePhantomGenerator::SizePreset::Small);
  SpinePhantomGenerator::DirectionType D;
  const double                         a = 30.0 * M_PI / 180.0;
  D.SetIdentity();
  D(0, 0) = std::cos(a);
  D(0, 1) = -std::sin(a);
  D(1, 0) = std::sin(a);
  D(1, 1) = std::cos(a);
  rotated->SetDirection(D);
  rotated->SetNoiseSigmaHU(0.0);
  rotated->Update();
  EXPECT_EQ(rotated->GetLabels()->GetDirection(), D);
  // Labels of the rotated grid at their physical points agree with the
  // reference grid's labels there (up to voxelisation at the boundaries).
  const auto *                                           rl = rotated->GetLabels();
  const auto *                                           ref = reference->GetLabels();
  size_t                                                 bone = 0, agree = 0;
  itk::ImageRegionConstIteratorWithIndex<LabelImageType> it(rl, rl->GetLargestPossibleRegion());
  for (; !it.IsAtEnd(); ++it)
  {
    if (it.Get() == 0)
    {
      continue;
    }
    itk::Point<double, 3> p;
    rl->TransformIndexToPhysicalPoint(it.GetIndex(), p);
    LabelImageType::IndexType idx;
    if (ref->TransformPhysicalPointToIndex(p, idx))
    {
      ++bone;
      agree += ref->GetPixel(idx) == it.Get();
    }
  }
  ASSERT_GT(bone, 10000u);
  EXPECT_GT(static_cast<double>(agree) / bone, 0.75);
}

TEST(SpinePhantomGenerator, MaterialVolumesFollowTheTruthPoses)
{
  auto       g = SmallPhantom(10.0);
  const auto centres = g->GetVertebraCenters();
  // World -> CT: p_ct = p + t for the whole spine; L3 moves by another 6 mm in z.
  CaseTruth truth;
  truth.Global = MakeRigidTransform(centres.at(22), 0, 0, 0, 6.0, 0, 0);
  for (const auto & kv : centres)
  {
    truth.Vertebrae[kv.first] = MakeRigidTransform(kv.second, 0, 0, 0, 6.0, 0, kv.first == 22 ? 8.0 : 0.0);
  }
  LabelImageType::Pointer worldLabels;
  auto                    tissue = g->GenerateTissueMap(g->GetCT(), truth, &worldLabels);
  const auto              before = ComputeLabelInfo(g->GetLabels());
  const auto              after = ComputeLabelInfo(worldLabels);
  ASSERT_EQ(after.size(), 5u);
  for (unsigned k = 0; k < 5; ++k)
  {
    EXPECT_NEAR(after[k].Centroid[0], before[k].Centroid[0] - 6.0, 0.3);
    EXPECT_NEAR(after[k].Centroid[2], before[k].Centroid[2] - (after[k].Label == 22 ? 8.0 : 0.0), 0.3);
    EXPECT_NEAR(static_cast<double>(after[k].NumberOfVoxels),
                static_cast<double>(before[k].NumberOfVoxels),
                0.08 * before[k].NumberOfVoxels);
  }
  // Densities: solid cortical bone is 1.85 g/cm^3 of bone, soft tissue ~1.
  auto       mats = g->GenerateMaterialVolumes(g->GetCT(), truth, 1);
  const auto n = tissue->GetBufferedRegion().GetNumberOfPixels();
  for (size_t i = 0; i < n; ++i)
  {
    double s, b;
    SpinePhantomGenerator::GetMaterialDensities(static_cast<Tissue>(tissue->GetBufferPointer()[i]), s, b);
    ASSERT_FLOAT_EQ(mats.SoftTissue->GetBufferPointer()[i], static_cast<float>(s));
    ASSERT_FLOAT_EQ(mats.Bone->GetBufferPointer()[i], static_cast<float>(b));
  }
  double s, b;
  SpinePhantomGenerator::GetMaterialDensities(Tissue::CorticalBone, s, b);
  EXPECT_NEAR(b, 1.85, 1e-12);
  SpinePhantomGenerator::GetMaterialDensities(Tissue::Muscle, s, b);
  EXPECT_NEAR(s, 1.05, 1e-12);
  EXPECT_EQ(b, 0.0);
  // Supersampled densities are partial-volume averages within [0, max].
  auto   ss = g->GenerateMaterialVolumes(g->GetCT(), truth, 2);
  double totalBone1 = 0, totalBone2 = 0;
  for (size_t i = 0; i < n; ++i)
  {
    totalBone1 += mats.Bone->GetBufferPointer()[i];
    totalBone2 += ss.Bone->GetBufferPointer()[i];
    ASSERT_LE(ss.Bone->GetBufferPointer()[i], 1.85f + 1e-5f);
  }
  EXPECT_NEAR(totalBone2 / totalBone1, 1.0, 0.1);
}

TEST(SpinePhantomGenerator, RejectsBadInput)
{
  auto g = SpinePhantomGenerator::New();
  EXPECT_THROW(g->SetLevels("L0-L5"), itk::ExceptionObject);
  EXPECT_THROW(g->SetLevels("L5-L1"), itk::ExceptionObject);
  EXPECT_THROW(g->SetLevels("T12"), itk::ExceptionObject);
  EXPECT_THROW(g->SetLevels(19, 23), itk::ExceptionObject);
  EXPECT_THROW(g->GetCT(), itk::ExceptionObject);
  g->SetCurvatureDegrees(120.0);
  EXPECT_THROW(g->Update(), itk::ExceptionObject);
  g->SetCurvatureDegrees(std::nan(""));
  EXPECT_THROW(g->Update(), itk::ExceptionObject);
  g->SetCurvatureDegrees(10.0);
  SpinePhantomGenerator::SpacingType sp;
  sp.Fill(0.0);
  g->SetSpacing(sp);
  EXPECT_THROW(g->Update(), itk::ExceptionObject);
  g->SetPreset(SpinePhantomGenerator::SizePreset::Small);
  SpinePhantomGenerator::DirectionType D;
  D.Fill(0.0);
  EXPECT_THROW(g->SetDirection(D), itk::ExceptionObject);
  g->SetLevels("L2-L3");
  g->SetVertebraPerturbation(24, MakeRigidTransform(itk::Point<double, 3>(), 0, 0, 0, 1, 0, 0));
  EXPECT_THROW(g->Update(), itk::ExceptionObject);
  g->ClearVertebraPerturbations();
  EXPECT_THROW(g->GetVertebraTransform(20), itk::ExceptionObject);
  // Material volumes: no grid, no global pose, a missing vertebra.
  CaseTruth truth;
  EXPECT_THROW(g->GenerateMaterialVolumes(nullptr, truth), itk::ExceptionObject);
  auto                                               grid = SpinePhantomGenerator::MaterialImageType::New();
  SpinePhantomGenerator::MaterialImageType::SizeType size;
  size.Fill(8);
  grid->SetRegions(size);
  EXPECT_THROW(g->GenerateMaterialVolumes(grid, truth), itk::ExceptionObject);
  truth.Global = MakeRigidTransform(itk::Point<double, 3>(), 0, 0, 0, 0, 0, 0);
  truth.Vertebrae[21] = truth.Global;
  EXPECT_THROW(g->GenerateMaterialVolumes(grid, truth), itk::ExceptionObject);
  truth.Vertebrae[22] = truth.Global;
  EXPECT_NO_THROW(g->GenerateMaterialVolumes(grid, truth));
  EXPECT_THROW(g->GenerateMaterialVolumes(grid, truth, 0), itk::ExceptionObject);
}

TEST(SpinePhantomGenerator, PerturbationMovesOneVertebraInTheCT)
{
  auto g = SpinePhantomGenerator::New();
  g->SetPreset(SpinePhantomGenerator::SizePreset::Small);
  g->SetNoiseSigmaHU(0.0);
  const auto c = g->GetVertebraCenters();
  g->SetVertebraPerturbation(23, MakeRigidTransform(c.at(23), 0, 0, 0, 4.0, 0, 0));
  g->Update();
  const auto moved = g->GetVertebraCenters();
  EXPECT_NEAR(moved.at(23)[0] - c.at(23)[0], 4.0, 1e-9);
  EXPECT_NEAR(moved.at(22)[0] - c.at(22)[0], 0.0, 1e-9);
  const auto info = GetLabelInfo(g->GetLabels(), 23);
  EXPECT_NEAR(info.Centroid[0], moved.at(23)[0], 0.5);
}

TEST(SpinePhantomGenerator, FacetsOfNeighboursNearlyTouch)
{
  auto g = SpinePhantomGenerator::New();
  g->SetPreset(SpinePhantomGenerator::SizePreset::Small);
  g->SetCurvatureDegrees(20.0);
  const auto centres = g->GetVertebraCenters();
  // The left L2/L3 facet joint, in L2's frame: lateral ~17 mm, ~28 mm behind
  // the body centre, at the level of the disc below.
  itk::Point<double, 3> local;
  local[0] = 17.0;
  local[1] = 28.5;
  local[2] = -17.5;
  const auto                                         joint = g->GetVertebraTransform(21)->TransformPoint(local);
  auto                                               grid = SpinePhantomGenerator::MaterialImageType::New();
  SpinePhantomGenerator::MaterialImageType::SizeType size;
  size[0] = 54;
  size[1] = 54;
  size[2] = 80;
  grid->SetRegions(size);
  SpinePhantomGenerator::SpacingType sp;
  sp.Fill(0.3);
  grid->SetSpacing(sp);
  itk::Point<double, 3> origin;
  for (unsigned d = 0; d < 3; ++d)
  {
    origin[d] = joint[d] - 0.5 * (size[d] - 1) * 0.3;
  }
  grid->SetOrigin(origin);
  // Render each vertebra alone (the other one moved far away).
  auto alone = [&](int keep) {
    CaseTruth truth;
    truth.Global = MakeRigidTransform(joint, 0, 0, 0, 0, 0, 0);
    for (const auto & kv : centres)
    {
      truth.Vertebrae[kv.first] = MakeRigidTransform(joint, 0, 0, 0, kv.first == keep ? 0.0 : 300.0, 0, 0);
    }
    LabelImageType::Pointer labels;
    g->GenerateTissueMap(grid, truth, &labels);
    return labels;
  };
  const auto                                             a = alone(21);
  const auto                                             b = alone(22);
  std::vector<itk::Point<double, 3>>                     pa, pb;
  size_t                                                 overlap = 0;
  itk::ImageRegionConstIteratorWithIndex<LabelImageType> it(a, a->GetLargestPossibleRegion());
  for (; !it.IsAtEnd(); ++it)
  {
    const bool inA = it.Get() == 21;
    const bool inB = b->GetPixel(it.GetIndex()) == 22;
    overlap += inA && inB;
    itk::Point<double, 3> p;
    a->TransformIndexToPhysicalPoint(it.GetIndex(), p);
    // The closest approach is near the joint; keep the pair search small.
    const bool near = p.EuclideanDistanceTo(joint) < 7.0;
    if (inA && near)
    {
      pa.push_back(p);
    }
    if (inB && near)
    {
      pb.push_back(p);
    }
  }
  ASSERT_GT(pa.size(), 200u);
  ASSERT_GT(pb.size(), 200u);
  EXPECT_EQ(overlap, 0u); // the articular processes do not interpenetrate
  double minDistance = 1e9;
  for (size_t i = 0; i < pa.size(); i += 1)
  {
    for (size_t j = 0; j < pb.size(); j += 1)
    {
      minDistance = std::min(minDistance, pa[i].SquaredEuclideanDistanceTo(pb[j]));
    }
  }
  minDistance = std::sqrt(minDistance);
  EXPECT_GT(minDistance, 0.25);
  EXPECT_LT(minDistance, 1.8) << pa.size() << " " << pb.size(); // ...but nearly touch
}
