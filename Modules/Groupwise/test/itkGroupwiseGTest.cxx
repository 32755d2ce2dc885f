/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkBCLC2Metric.h"
#include "itkBiomechanicalConstraintTerm.h"
#include "itkGroupwiseLC2Metric.h"
#include "itkLC2Metric.h"
#include "itkPatchLC2.h"
#include "itkSpineRegGroupwiseRegistration.h"
#include "itkSpineRegIO.h"
#include "itkSpineRegLabelUtilities.h"
#include "itkSpineRegRigidPose.h"
#include "itkSpineRegVertebraPerturbation.h"
#include "itkUltrasoundSimulationFilter.h"
#include "itkVertebraCompositingFilter.h"
#include "itkVertebraRigidParameterization.h"

#include "itkAffineTransform.h"
#include "itkImageRegionIteratorWithIndex.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <random>

namespace
{
using itk::spinereg::CTImageType;
using itk::spinereg::LabelImageType;
using itk::spinereg::RigidTransformType;
using itk::spinereg::UltrasoundImageType;
using PointType = itk::Point<double, 3>;
using VectorType = itk::Vector<double, 3>;
using Param = itk::VertebraRigidParameterization;
using Term = itk::BiomechanicalConstraintTerm;

constexpr double kPi = 3.14159265358979323846;

PointType
Pt(double x, double y, double z)
{
  PointType p;
  p[0] = x;
  p[1] = y;
  p[2] = z;
  return p;
}
VectorType
Vec(double x, double y, double z)
{
  VectorType v;
  v[0] = x;
  v[1] = y;
  v[2] = z;
  return v;
}

/** A CT with two box "vertebrae" (labels 20, 21) in soft tissue of 30 HU. */
struct Scene
{
  CTImageType::Pointer    CT;
  LabelImageType::Pointer Labels;
};

Scene
MakeScene(double spacing = 1.0, bool rotatedDirection = false)
{
  Scene s;
  s.CT = CTImageType::New();
  s.Labels = LabelImageType::New();
  CTImageType::RegionType region;
  CTImageType::SizeType   size = { { 60, 60, 60 } };
  region.SetSize(size);
  CTImageType::SpacingType sp;
  sp.Fill(spacing);
  for (auto * img :
       { static_cast<itk::ImageBase<3> *>(s.CT.GetPointer()), static_cast<itk::ImageBase<3> *>(s.Labels.GetPointer()) })
  {
    img->SetRegions(region);
    img->SetSpacing(sp);
    if (rotatedDirection)
    {
      CTImageType::DirectionType d;
      d.Fill(0.0);
      d(0, 1) = 1.0;
      d(1, 0) = -1.0;
      d(2, 2) = 1.0;
      img->SetDirection(d);
      img->SetOrigin(Pt(0.0, 59.0 * spacing, 0.0));
    }
  }
  s.CT->Allocate();
  s.Labels->Allocate();
  for (itk::ImageRegionIteratorWithIndex<CTImageType> it(s.CT, region); !it.IsAtEnd(); ++it)
  {
    const auto i = it.GetIndex();
    float      v = 30.0f;
    int        l = 0;
    const bool inXY = i[0] >= 18 && i[0] <= 42 && i[1] >= 20 && i[1] <= 40;
    if (inXY && i[2] >= 10 && i[2] <= 24)
    {
      v = 600.0f + 10.0f * (i[0] % 3) + 20.0f * (i[2] % 2);
      l = 20;
    }
    else if (inXY && i[2] >= 31 && i[2] <= 45)
    {
      v = 900.0f - 15.0f * (i[1] % 4);
      l = 21;
    }
    it.Set(v);
    s.Labels->SetPixel(i, static_cast<unsigned char>(l));
  }
  return s;
}

/** Three passes of a 3-voxel box filter along each axis (a smooth, bone-like edge). */
void
Smooth(CTImageType * img)
{
  const auto         n = img->GetBufferedRegion().GetSize();
  const long         st[3] = { 1, long(n[0]), long(n[0] * n[1]) };
  float *            p = img->GetBufferPointer();
  std::vector<float> tmp(n[0] * n[1] * n[2]);
  for (int pass = 0; pass < 3; ++pass)
  {
    for (int a = 0; a < 3; ++a)
    {
      std::copy(p, p + tmp.size(), tmp.begin());
      for (long k = 0; k < long(n[2]); ++k)
        for (long j = 0; j < long(n[1]); ++j)
          for (long i = 0; i < long(n[0]); ++i)
          {
            const long idx[3] = { i, j, k };
            const long v = i + st[1] * j + st[2] * k;
            const long lo = idx[a] > 0 ? v - st[a] : v, hi = idx[a] + 1 < long(n[a]) ? v + st[a] : v;
            p[v] = (tmp[lo] + tmp[v] + tmp[hi]) / 3.0f;
          }
    }
  }
}

Param::Pointer
IdentityBlocks(const LabelImageType * labels)
{
  auto p = Param::New();
  p->InitializeFromPose(itk::spinereg::ComputeLabelInfo(labels), nullptr);
  return p;
}

/** Identity blocks but vertebra 21's (the second block), shifted along the
 * world z axis: T_21(p) = p + (0, 0, dz). */
Param::Pointer
BlocksWithVertebra21Shifted(const LabelImageType * labels, double dz)
{
  auto p = IdentityBlocks(labels);
  auto q = p->GetParameters();
  q[6 + 5] = dz;
  p->SetParameters(q);
  return p;
}

/** Gives the scene's soft tissue (unlabelled voxels) base + index[axis] HU, so
 * that where a voxel's value came from shows in the composed CT. */
void
SetSoftTissueRamp(const Scene & s, float base, unsigned axis)
{
  for (itk::ImageRegionIteratorWithIndex<CTImageType> it(s.CT, s.CT->GetBufferedRegion()); !it.IsAtEnd(); ++it)
  {
    if (s.Labels->GetPixel(it.GetIndex()) == 0)
    {
      it.Set(base + static_cast<float>(it.GetIndex()[axis]));
    }
  }
}

/** A compositing filter of the scene's blocks on the CT's grid, fill -42 HU, box margins 2 mm. */
itk::VertebraCompositingFilter::Pointer
MakeCompositor(const Scene & s, Param * p)
{
  auto f = itk::VertebraCompositingFilter::New();
  f->SetCT(s.CT);
  f->SetLabelImage(s.Labels);
  f->SetParameterization(p);
  f->SetOutputGridFromImage(s.CT);
  f->SetAutomaticFillValue(false);
  f->SetFillValue(-42.0);
  f->SetBoxMarginMM(2.0);
  return f;
}

/** An output grid of 1 mm voxels, identity direction. */
void
SetUnitGrid(itk::VertebraCompositingFilter * f, const CTImageType::SizeType & size, const PointType & origin)
{
  CTImageType::SpacingType sp;
  sp.Fill(1.0);
  CTImageType::DirectionType dir;
  dir.SetIdentity();
  f->SetOutputGrid(size, origin, sp, dir);
}

/** Rotation matrix of a rotation vector. */
itk::Matrix<double, 3, 3>
ExpSO3(const VectorType & r)
{
  const double              th = r.GetNorm();
  itk::Matrix<double, 3, 3> k, m;
  k.Fill(0.0);
  m.SetIdentity();
  if (th < 1e-15)
  {
    return m;
  }
  const VectorType a = r / th;
  k(0, 1) = -a[2];
  k(0, 2) = a[1];
  k(1, 0) = a[2];
  k(1, 2) = -a[0];
  k(2, 0) = -a[1];
  k(2, 1) = a[0];
  const itk::Matrix<double, 3, 3> k2 = k * k;
  for (int i = 0; i < 3; ++i)
  {
    for (int j = 0; j < 3; ++j)
    {
      m(i, j) += std::sin(th) * k(i, j) + (1.0 - std::cos(th)) * k2(i, j);
    }
  }
  return m;
}

/** Block transform T_1 with T_0 = identity such that Q = T_0 o T_1^-1 has
 * rotation vector rv and moves the reference point r by t. */
RigidTransformType::Pointer
BlockFromRelativeMotion(const PointType & r, const VectorType & t, const VectorType & rv, const PointType & centre)
{
  auto q = itk::AffineTransform<double, 3>::New();
  q->SetMatrix(ExpSO3(rv));
  q->SetCenter(r);
  q->SetTranslation(t);
  auto inv = itk::AffineTransform<double, 3>::New();
  q->GetInverse(inv);
  return itk::spinereg::ToRigidTransform(inv, centre);
}
} // namespace

// ---------------------------------------------------------------- parameterisation

TEST(VertebraRigidParameterization, BlocksFollowThePoseAndRoundTripThroughFiles)
{
  auto scene = MakeScene();
  auto infos = itk::spinereg::ComputeLabelInfo(scene.Labels);
  auto pose = itk::spinereg::MakeRigidTransform(Pt(30, 30, 30), 0.05, -0.03, 0.1, 2.0, -1.0, 3.0);
  auto p = Param::New();
  p->InitializeFromPose(infos, pose);
  ASSERT_EQ(p->GetNumberOfBlocks(), 2u);
  EXPECT_EQ(p->GetNumberOfParameters(), 12u);
  EXPECT_EQ(p->GetLabel(0), 20);
  EXPECT_EQ(p->GetBlockOfLabel(21), 1);
  EXPECT_EQ(p->GetBlockOfLabel(7), -1);
  const auto inv = itk::spinereg::InvertRigid(pose);
  for (unsigned b = 0; b < 2; ++b)
  {
    // Each block maps like the pose and rotates about its vertebra's centroid seen in the world.
    const auto c = inv->TransformPoint(infos[b].Centroid);
    EXPECT_LT((p->GetTransform(b)->GetCenter() - c).GetNorm(), 1e-9);
    for (const auto & x : { Pt(0, 0, 0), Pt(10, 50, -20) })
    {
      EXPECT_LT((p->GetTransform(b)->TransformPoint(x) - pose->TransformPoint(x)).GetNorm(), 1e-9);
    }
  }
  // Parameters: block by block, round trip, update, size checks.
  auto         q = p->GetParameters();
  const double ty = p->GetTransform(1)->GetTranslation()[1];
  q[6 + 4] += 1.5;
  p->SetParameters(q);
  EXPECT_NEAR(p->GetTransform(1)->GetTranslation()[1], ty + 1.5, 1e-9);
  EXPECT_NEAR(p->GetTransform(0)->GetTranslation()[1], q[4], 1e-12);
  Param::ParametersType d(12);
  d.Fill(0.0);
  d[0] = 0.01;
  p->UpdateParameters(d, 2.0);
  EXPECT_NEAR(p->GetParameters()[0], q[0] + 0.02, 1e-12);
  Param::ParametersType wrong(7);
  wrong.Fill(0.0);
  EXPECT_THROW(p->SetParameters(wrong), itk::ExceptionObject);
  auto nan = p->GetParameters();
  nan[3] = std::nan("");
  EXPECT_THROW(p->SetParameters(nan), itk::ExceptionObject);
  // The whole spine moved in the fixed space: every block's T_b'(x + d) = T_b(x), rotations unchanged, the
  // parameters themselves not set.
  {
    const auto before = p->DeepCopy();
    const auto v = VectorType(std::array<double, 3>{ { 0.4, -2.5, 1.25 } }.data());
    const auto moved = p->GetParametersMovedInFixedSpace(v);
    EXPECT_EQ(p->GetParameters(), before->GetParameters());
    auto m = p->DeepCopy();
    m->SetParameters(moved);
    for (unsigned b = 0; b < 2; ++b)
    {
      for (unsigned i = 0; i < 3; ++i)
      {
        EXPECT_EQ(moved[6 * b + i], before->GetParameters()[6 * b + i]);
      }
      for (const auto & x : { Pt(0, 0, 0), Pt(10, 50, -20) })
      {
        EXPECT_LT((m->GetTransform(b)->TransformPoint(x + v) - before->GetTransform(b)->TransformPoint(x)).GetNorm(),
                  1e-9);
      }
    }
  }

  // Files: DIR/vertebra_<label>.tfm.
  const std::string dir = std::string(::testing::TempDir()) + "/spinereg_gw_tfm_" + std::to_string(::getpid());
  p->WriteTransforms(dir);
  EXPECT_TRUE(itk::spinereg::FileIsReadable(dir + "/vertebra_20.tfm"));
  auto r = Param::ReadTransforms(dir, { 21, 20 });
  ASSERT_EQ(r->GetNumberOfBlocks(), 2u);
  for (unsigned b = 0; b < 2; ++b)
  {
    EXPECT_EQ(r->GetLabel(b), p->GetLabel(b));
    const auto x = Pt(3, -4, 17);
    EXPECT_LT((r->GetTransform(b)->TransformPoint(x) - p->GetTransform(b)->TransformPoint(x)).GetNorm(), 1e-6);
  }
  EXPECT_THROW(Param::ReadTransforms(dir, { 22 }), itk::ExceptionObject);
  EXPECT_THROW(p->SetBlocks({ 20, 20 }, { pose, pose }), itk::ExceptionObject);
}

// ---------------------------------------------------------------- biomechanics

namespace
{
Term::Pointer
MakeTerm(Param * p, const std::vector<PointType> & centres, Term::RestPoseEnum rest = Term::RestPoseEnum::CT)
{
  auto t = Term::New();
  t->SetParameterization(p);
  t->SetCenters(centres);
  t->SetRestPose(rest);
  t->Initialize();
  return t;
}
} // namespace

TEST(BiomechanicalConstraintTerm, ZeroAtRestOneAtTheNormalisingDisplacementAveragedOverPairs)
{
  const std::vector<PointType> centres = { Pt(0, 0, 60), Pt(1, 2, 30), Pt(0, 4, 0) };
  // All blocks equal (the spine moved rigidly, keeping its CT shape): E = 0.
  auto common = itk::spinereg::MakeRigidTransform(Pt(5, 5, 30), 0.2, -0.1, 0.3, 7, -3, 2);
  auto p = Param::New();
  p->SetBlocks({ 20, 21, 22 }, { common, common, common });
  auto term = MakeTerm(p, centres);
  EXPECT_EQ(term->GetNumberOfPairs(), 2u);
  EXPECT_NEAR(term->GetValue(), 0.0, 1e-20);

  // Block 1 moved relative to block 0 by x_max exactly (40 mm, 40 deg on every
  // axis by default), block 2 moving with block 1: pair 0 has E = 1, pair 1 has E = 0.
  const double xt = term->GetNormalisingTranslationMM();
  EXPECT_DOUBLE_EQ(xt, 40.0);
  EXPECT_DOUBLE_EQ(term->GetNormalisingRotationDegrees(), 40.0);
  const double    a = term->GetNormalisingRotationDegrees() * kPi / 180.0;
  const PointType mid = Pt(0.5, 1.0, 45.0);
  auto            id = RigidTransformType::New();
  auto            t1 = BlockFromRelativeMotion(mid, Vec(xt, xt, xt), Vec(a, a, a), Pt(1, 2, 30));
  p->SetBlocks({ 20, 21, 22 }, { id, t1, t1 });
  term = MakeTerm(p, centres);
  const auto x = term->ComputeRelativeMotion(0);
  for (int i = 0; i < 3; ++i)
  {
    EXPECT_NEAR(x[i], xt, 1e-9);
    EXPECT_NEAR(x[i + 3], a, 1e-9);
  }
  EXPECT_NEAR(term->ComputeNormalizedPairEnergy(0), 1.0, 1e-9);
  EXPECT_NEAR(term->ComputeNormalizedPairEnergy(1), 0.0, 1e-12);
  EXPECT_NEAR(term->GetValue(), 0.5, 1e-9);

  // A pure 10 mm lateral shift with the default K: U = 1/2 100 N/mm 100 mm^2 over U_max.
  auto t2 = BlockFromRelativeMotion(mid, Vec(10, 0, 0), Vec(0, 0, 0), Pt(1, 2, 30));
  p->SetBlocks({ 20, 21 }, { id, t2 });
  term = MakeTerm(p, { centres[0], centres[1] });
  const auto   k = Term::GetDefaultStiffness();
  double       umax = 0.0;
  const double xm[6] = { xt, xt, xt, a, a, a };
  for (int i = 0; i < 6; ++i)
  {
    umax += 0.5 * k(i, i) * xm[i] * xm[i];
  }
  EXPECT_NEAR(term->GetValue(), 0.5 * 100.0 * 100.0 / umax, 1e-9);
  // Default K: 1.5 N m/deg = 1500 N mm/deg = 85943.7 N mm/rad.
  EXPECT_NEAR(k(3, 3), 1500.0 * 180.0 / kPi, 1e-6);
  EXPECT_NEAR(k(2, 2), 1000.0, 1e-12);

  // A single vertebra has no pair: E = 0.
  auto single = Param::New();
  single->SetBlocks({ 20 }, { t1 });
  EXPECT_EQ(MakeTerm(single, { centres[0] })->GetValue(), 0.0);
}

TEST(BiomechanicalConstraintTerm, ThesisRestPoseUsesTheAxialCentreDistance)
{
  // Centres 30 mm apart along z with a 4 mm AP offset: in the thesis' rest
  // pose the CT itself is off-rest by (0, 4, 30 - |(0,4,30)|).
  const std::vector<PointType> centres = { Pt(0, 0, 30), Pt(0, 4, 0) };
  auto                         id = RigidTransformType::New();
  auto                         p = Param::New();
  p->SetBlocks({ 20, 21 }, { id, id });
  auto       term = MakeTerm(p, centres, Term::RestPoseEnum::AxialDistance);
  const auto x = term->ComputeRelativeMotion(0);
  EXPECT_NEAR(x[0], 0.0, 1e-12);
  EXPECT_NEAR(x[1], 4.0, 1e-12);
  EXPECT_NEAR(x[2], -30.0 + std::sqrt(16.0 + 900.0), 1e-12);
  EXPECT_GT(term->GetValue(), 0.0);
  EXPECT_NEAR(MakeTerm(p, centres)->GetValue(), 0.0, 1e-20);
}

TEST(BiomechanicalConstraintTerm, RestShapeMeasuresTheMotionFromTheRestingSpine)
{
  // The CT's vertebrae were displaced: vertebra b of the CT is the resting
  // spine's vertebra moved by P_b^-1 (P_b: CT point -> resting-spine point).
  // Blocks P_b^-1 o G (the displaced vertebrae brought to one common pose G)
  // put the spine in its resting shape: E = 0 with the rest shape, E > 0 without.
  const std::vector<PointType>                  centres = { Pt(0, 0, 60), Pt(1, 2, 30), Pt(0, 4, 0) };
  std::vector<RigidTransformType::Pointer>      perturbations;
  std::vector<RigidTransformType::ConstPointer> shape;
  for (unsigned b = 0; b < 3; ++b)
  {
    perturbations.push_back(
      itk::spinereg::MakeRigidTransform(centres[b], 0.05 * b - 0.04, 0.03, -0.06 * b, 2.0 - b, 1.5 * b, -3.0));
    shape.emplace_back(perturbations.back().GetPointer());
  }
  auto g = itk::spinereg::MakeRigidTransform(Pt(5, 5, 30), 0.2, -0.1, 0.3, 7, -3, 2);
  std::vector<RigidTransformType::Pointer> blocks;
  for (unsigned b = 0; b < 3; ++b)
  {
    blocks.push_back(itk::spinereg::ComposeRigid(itk::spinereg::InvertRigid(perturbations[b]), g));
  }
  auto p = Param::New();
  p->SetBlocks({ 20, 21, 22 }, blocks);
  auto with = Term::New();
  with->SetParameterization(p);
  with->SetCenters(centres);
  with->SetRestShapeTransforms(shape);
  with->Initialize();
  EXPECT_NEAR(with->GetValue(), 0.0, 1e-18);
  EXPECT_GT(MakeTerm(p, centres)->GetValue(), 6e-5);

  // Any blocks T_b: the same E as a term without rest shape whose blocks are
  // P_b o T_b and centres P_b(c_b), for both rest definitions.
  std::vector<RigidTransformType::Pointer> moved, composed;
  std::vector<PointType>                   restCentres;
  for (unsigned b = 0; b < 3; ++b)
  {
    moved.push_back(itk::spinereg::MakeRigidTransform(centres[b], 0.02 * b, -0.05, 0.04, 3.0 * b, -1.0, 2.0));
    composed.push_back(itk::spinereg::ComposeRigid(perturbations[b], moved.back()));
    restCentres.push_back(perturbations[b]->TransformPoint(centres[b]));
  }
  auto pc = Param::New();
  pc->SetBlocks({ 20, 21, 22 }, composed);
  for (auto rest : { Term::RestPoseEnum::CT, Term::RestPoseEnum::AxialDistance })
  {
    p->SetBlocks({ 20, 21, 22 }, moved);
    with->SetRestPose(rest);
    with->Initialize();
    const double expected = MakeTerm(pc, restCentres, rest)->GetValue();
    EXPECT_GT(expected, 6e-5);
    EXPECT_NEAR(with->GetValue(), expected, 1e-12 * std::max(1.0, expected));
    // Centres alone (without the rest shape) do not give it.
    EXPECT_GT(std::abs(MakeTerm(p, centres, rest)->GetValue() - expected), 6e-6);
  }

  // One transform per block, none null.
  with->SetRestShapeTransforms({ shape[0], shape[1] });
  EXPECT_THROW(with->Initialize(), itk::ExceptionObject);
  with->SetRestShapeTransforms({ shape[0], nullptr, shape[2] });
  EXPECT_THROW(with->Initialize(), itk::ExceptionObject);
}

TEST(BiomechanicalConstraintTerm, StiffnessChecksAndUnits)
{
  // Symmetric PSD (B^T B, rank deficient) accepted; non-PSD and non-symmetric rejected.
  Term::StiffnessMatrixType        b;
  std::mt19937                     rng(5);
  std::normal_distribution<double> n(0.0, 1.0);
  for (int i = 0; i < 6; ++i)
  {
    for (int j = 0; j < 6; ++j)
    {
      b(i, j) = i < 4 ? n(rng) : 0.0;
    }
  }
  const Term::StiffnessMatrixType psd(b.GetTranspose() * b.GetVnlMatrix());
  EXPECT_NO_THROW(Term::CheckStiffness(psd, "psd"));
  Term::StiffnessMatrixType bad = Term::GetDefaultStiffness();
  bad(0, 0) = -1.0;
  EXPECT_THROW(Term::CheckStiffness(bad, "negative"), itk::ExceptionObject);
  Term::StiffnessMatrixType asym = Term::GetDefaultStiffness();
  asym(0, 1) = 5.0;
  EXPECT_THROW(Term::CheckStiffness(asym, "asymmetric"), itk::ExceptionObject);
  // Indefinite although every diagonal entry is positive.
  Term::StiffnessMatrixType indef;
  indef.SetIdentity();
  indef(0, 1) = indef(1, 0) = 2.0;
  EXPECT_THROW(Term::CheckStiffness(indef, "indefinite"), itk::ExceptionObject);

  auto id = RigidTransformType::New();
  auto p = Param::New();
  p->SetBlocks({ 20, 21 }, { id, id });
  auto t = Term::New();
  t->SetParameterization(p);
  t->SetCenters({ Pt(0, 0, 30), Pt(0, 0, 0) });
  t->SetStiffnessMatrices({ indef });
  EXPECT_THROW(t->Initialize(), itk::ExceptionObject);
  t->SetStiffnessMatrices({ psd, psd });
  EXPECT_THROW(t->Initialize(), itk::ExceptionObject); // two matrices for one pair
  t->SetStiffnessMatrices({ psd });
  EXPECT_NO_THROW(t->Initialize());

  // File in m and deg: 100000 N/m = 100 N/mm; 1 N m/deg = 57295.8 N mm/rad;
  // coupling 2 N/deg = 114.6 N/rad (row t, column r) and 114.6 N (row r, column t).
  const std::string file = std::string(::testing::TempDir()) + "/spinereg_gw_k_" + std::to_string(::getpid()) + ".json";
  {
    std::ofstream o(file);
    o << R"({"units": {"length": "m", "angle": "deg"},
             "levels": {"L1-L2": {"matrix": [100000,0,0,0,2,0, 0,100000,0,0,0,0, 0,0,1000000,0,0,0,
                                             0,0,0,1,0,0, 114.59155902616465,0,0,0,1,0, 0,0,0,0,0,3]}}})";
  }
  const auto ks = Term::ReadStiffnessFile(file, { 21, 20, 22 });
  ASSERT_EQ(ks.size(), 2u);
  EXPECT_NEAR(ks[0](0, 0), 100.0, 1e-9);
  EXPECT_NEAR(ks[0](2, 2), 1000.0, 1e-9);
  EXPECT_NEAR(ks[0](3, 3), 1000.0 * 180.0 / kPi, 1e-6);
  EXPECT_NEAR(ks[0](0, 4), 2.0 * 180.0 / kPi, 1e-9);
  EXPECT_NEAR(ks[0](4, 0), 2.0 * 180.0 / kPi, 1e-9);
  // L2-L3 is not in the file: the default.
  EXPECT_NEAR(ks[1](2, 2), Term::GetDefaultStiffness()(2, 2), 1e-12);
  {
    std::ofstream o(file);
    o << R"({"levels": {"20-21": {"diagonal": [1, 1, -5, 1, 1, 1]}}})";
  }
  EXPECT_THROW(Term::ReadStiffnessFile(file, { 20, 21 }), itk::ExceptionObject);
  std::remove(file.c_str());
  EXPECT_THROW(Term::ReadStiffnessFile(file, { 20, 21 }), itk::ExceptionObject);
}

TEST(BiomechanicalConstraintTerm, AnalyticDerivativeMatchesFiniteDifferences)
{
  std::mt19937                             rng(11);
  std::uniform_real_distribution<double>   u(-1.0, 1.0);
  const std::vector<PointType>             centres = { Pt(2, -1, 65), Pt(0, 1, 33), Pt(-1, 3, 0), Pt(1, 6, -31) };
  std::vector<RigidTransformType::Pointer> ts;
  for (unsigned b = 0; b < centres.size(); ++b)
  {
    ts.push_back(itk::spinereg::MakeRigidTransform(
      centres[b] + Vec(3, -2, 1), 0.2 * u(rng), 0.2 * u(rng), 0.2 * u(rng), 6 * u(rng), 6 * u(rng), 6 * u(rng)));
  }
  // A full (coupled) PSD stiffness for one pair.
  Term::StiffnessMatrixType b;
  for (int i = 0; i < 6; ++i)
  {
    for (int j = 0; j < 6; ++j)
    {
      b(i, j) = u(rng) * (i < 3 ? 10.0 : 300.0);
    }
  }
  const Term::StiffnessMatrixType coupled(b.GetTranspose() * b.GetVnlMatrix());
  // A rest shape (rotations and shifts per block) for the second pass of each rest pose.
  std::vector<RigidTransformType::ConstPointer> shape;
  for (unsigned b = 0; b < centres.size(); ++b)
  {
    shape.emplace_back(itk::spinereg::MakeRigidTransform(
      centres[b], 0.1 * u(rng), 0.1 * u(rng), 0.1 * u(rng), 4 * u(rng), 4 * u(rng), 4 * u(rng)));
  }
  for (const int pass : { 0, 1, 2, 3 })
  {
    const auto rest = pass % 2 ? Term::RestPoseEnum::AxialDistance : Term::RestPoseEnum::CT;
    auto       p = Param::New();
    p->SetBlocks({ 20, 21, 22, 23 }, ts);
    auto t = Term::New();
    t->SetParameterization(p);
    t->SetCenters(centres);
    t->SetRestPose(rest);
    if (pass >= 2)
    {
      t->SetRestShapeTransforms(shape);
    }
    t->SetStiffnessMatrices({ Term::GetDefaultStiffness(), coupled, Term::GetDefaultStiffness() });
    t->Initialize();
    Term::MeasureType    e;
    Term::DerivativeType g, d;
    t->GetValueAndGradient(e, g);
    t->GetDerivative(d);
    EXPECT_GT(e, 0.0);
    const auto p0 = p->GetParameters();
    ASSERT_EQ(g.GetSize(), p0.GetSize());
    for (unsigned i = 0; i < p0.GetSize(); ++i)
    {
      const double h = (i % 6) < 3 ? 1e-6 : 1e-5;
      auto         q = p0;
      q[i] = p0[i] + h;
      p->SetParameters(q);
      const double fp = t->GetValue();
      q[i] = p0[i] - h;
      p->SetParameters(q);
      const double fm = t->GetValue();
      p->SetParameters(p0);
      const double fd = (fp - fm) / (2.0 * h);
      EXPECT_NEAR(g[i], fd, 1e-6 * std::max(1.0, std::abs(fd))) << "parameter " << i << ", pass " << pass;
      EXPECT_DOUBLE_EQ(d[i], -g[i]);
    }
  }
}

// ---------------------------------------------------------------- compositing

TEST(VertebraCompositingFilter, IdentityReproducesTheCTOverlapTakesTheMaximumGapsGetTheFill)
{
  for (bool rotated : { false, true })
  {
    auto scene = MakeScene(1.0, rotated);
    auto p = IdentityBlocks(scene.Labels);
    auto f = itk::VertebraCompositingFilter::New();
    f->SetCT(scene.CT);
    f->SetLabelImage(scene.Labels);
    f->SetParameterization(p);
    f->SetOutputGridFromImage(scene.CT);
    f->Update();
    EXPECT_NEAR(f->GetEffectiveFillValue(), 30.0, 1e-6); // the median soft tissue of the boxes
    const CTImageType * out = f->GetOutput();
    size_t              checked = 0;
    for (itk::ImageRegionIteratorWithIndex<CTImageType> it(scene.CT, scene.CT->GetBufferedRegion()); !it.IsAtEnd();
         ++it)
    {
      if (scene.Labels->GetPixel(it.GetIndex()) != 0)
      {
        ASSERT_NEAR(out->GetPixel(it.GetIndex()), it.Get(), 1e-3) << it.GetIndex();
        ++checked;
      }
    }
    EXPECT_GT(checked, 10000u);
    EXPECT_EQ(f->GetOverlapImage()->GetPixel({ { 0, 0, 0 } }), 1);
  }

  auto scene = MakeScene();
  // Vertebra 21 (z 31..45) moved down by 12 mm in the world: T_21(p) = p + (0, 0, 12).
  auto p = BlocksWithVertebra21Shifted(scene.Labels, 12.0);
  auto f = MakeCompositor(scene, p);
  f->Update();
  const CTImageType * out = f->GetOutput();
  auto                at = [&](long i, long j, long k) {
    CTImageType::IndexType idx = { { i, j, k } };
    return out->GetPixel(idx);
  };
  auto ct = [&](long i, long j, long k) {
    CTImageType::IndexType idx = { { i, j, k } };
    return scene.CT->GetPixel(idx);
  };
  // z 19..24: both vertebrae; the maximum (21's 900 - 15 (j % 4) beats 20's <= 630).
  for (long k : { 19, 21, 24 })
  {
    for (long j : { 20, 23, 33 })
    {
      EXPECT_NEAR(at(30, j, k), std::max(ct(30, j, k), ct(30, j, k + 12)), 1e-3) << j << " " << k;
      EXPECT_NEAR(at(30, j, k), ct(30, j, k + 12), 1e-3);
    }
  }
  // z 12: vertebra 20's bone against 21's box soft tissue (30 HU): the bone stays.
  EXPECT_NEAR(at(30, 25, 12), ct(30, 25, 12), 1e-3);
  // z 40: left by 21, outside 20's box (z <= 26 + margin) and 21's box seen through T_21 (z >= 17): fill.
  EXPECT_NEAR(at(30, 30, 40), -42.0, 1e-6);
  // z 5 (below both boxes... 20's box starts at z 8) is a gap too, but still inside the CT.
  EXPECT_NEAR(at(30, 30, 5), -42.0, 1e-6);
  EXPECT_EQ(f->GetOverlapImage()->GetPixel({ { 30, 30, 5 } }), 1);

  // Row ranges: only the requested voxels are written; a grid beyond the CT has no overlap.
  std::vector<float>                      hu(out->GetBufferedRegion().GetNumberOfPixels(), 12345.0f);
  std::vector<unsigned char>              ov(hu.size(), 7);
  std::vector<const RigidTransformType *> t = { p->GetTransform(0), p->GetTransform(1) };
  f->Composite(
    t,
    hu.data(),
    ov.data(),
    [](itk::SizeValueType row, int & lo, int & hi) {
      lo = row % 2 ? 10 : 0;
      hi = row % 2 ? 20 : 0;
    },
    nullptr);
  const size_t row0 = 30 + 60 * 12, row1 = 31 + 60 * 12;
  EXPECT_EQ(hu[row0 * 60 + 15], 12345.0f);
  EXPECT_EQ(ov[row0 * 60 + 15], 7);
  EXPECT_EQ(hu[row1 * 60 + 9], 12345.0f);
  EXPECT_NEAR(hu[row1 * 60 + 15], out->GetBufferPointer()[row1 * 60 + 15], 1e-4);
  EXPECT_EQ(ov[row1 * 60 + 15], 1);

  auto far = f->GetOutput();
  (void)far;
  auto g = itk::VertebraCompositingFilter::New();
  g->SetCT(scene.CT);
  g->SetLabelImage(scene.Labels);
  g->SetParameterization(p);
  SetUnitGrid(g, { { 5, 5, 5 } }, Pt(500, 500, 500));
  g->Update();
  EXPECT_EQ(g->GetOverlapImage()->GetPixel({ { 2, 2, 2 } }), 0);
  EXPECT_NEAR(g->GetOutput()->GetPixel({ { 2, 2, 2 } }), g->GetEffectiveFillValue(), 1e-6);

  // Bad input: a block label absent from the label map; no label map.
  auto bad = Param::New();
  bad->SetBlocks({ 20, 23 }, { p->GetTransform(0), p->GetTransform(1) });
  g->SetParameterization(bad);
  EXPECT_THROW(g->Update(), itk::ExceptionObject);
  auto h = itk::VertebraCompositingFilter::New();
  h->SetCT(scene.CT);
  h->SetParameterization(p);
  h->SetOutputGridFromImage(scene.CT);
  EXPECT_THROW(h->Update(), itk::ExceptionObject);
}

TEST(VertebraCompositingFilter, SoftTissueBackgroundStaysBlocksCarryOnlyTheirVertebra)
{
  auto scene = MakeScene();
  // Vertebra 21 moved down by 12 mm in the world: T_21(p) = p + (0, 0, 12); the background stays (identity).
  auto p = BlocksWithVertebra21Shifted(scene.Labels, 12.0);
  auto identity = RigidTransformType::New();
  auto f = MakeCompositor(scene, p);
  f->SetBackgroundTransform(identity);
  f->SetInpaintBackground(false); // the vertebrae's background voxels get the fill
  f->Update();
  const CTImageType *    out = f->GetOutput();
  const auto             size = scene.CT->GetBufferedRegion().GetSize();
  const long             nz = static_cast<long>(size[2]);
  size_t                 movedBone = 0, keptSoftTissue = 0, vacated = 0;
  CTImageType::IndexType idx;
  for (long k = 0; k < nz; ++k)
  {
    for (long j = 0; j < static_cast<long>(size[1]); ++j)
    {
      for (long i = 0; i < static_cast<long>(size[0]); ++i)
      {
        idx = { { i, j, k } };
        const int   l = scene.Labels->GetPixel(idx);
        const float v = scene.CT->GetPixel(idx);
        // Background: the CT with every vertebra filled; block 20: its own voxels; block 21: its own voxels 12 mm up.
        float expected = l != 0 ? -42.0f : v;
        if (l == 20)
        {
          expected = std::max(expected, v);
        }
        if (k + 12 < nz)
        {
          CTImageType::IndexType up = { { i, j, k + 12 } };
          if (scene.Labels->GetPixel(up) == 21)
          {
            expected = std::max(expected, scene.CT->GetPixel(up));
            ++movedBone;
          }
        }
        if (l == 0 && expected == v)
        {
          ++keptSoftTissue;
        }
        if (l == 21 && expected == -42.0f)
        {
          ++vacated;
        }
        ASSERT_NEAR(out->GetPixel(idx), expected, 1e-3) << idx;
      }
    }
  }
  EXPECT_GT(movedBone, 1000u);
  EXPECT_GT(keptSoftTissue, 10000u);
  EXPECT_GT(vacated, 100u);
  // Switching the background off again restores the boxes' own soft tissue (a gap gets the fill).
  f->SetBackgroundTransform(nullptr);
  f->Update();
  EXPECT_NEAR(f->GetOutput()->GetPixel({ { 30, 30, 5 } }), -42.0, 1e-6);
}

TEST(VertebraCompositingFilter, ATissueShellMovesWithItsVertebra)
{
  auto scene = MakeScene();
  // Soft tissue of 30 + k HU (k: the z index): tissue moved from 12 voxels higher is brighter.
  SetSoftTissueRamp(scene, 30.0f, 2);
  auto p = BlocksWithVertebra21Shifted(scene.Labels, 12.0);
  auto identity = RigidTransformType::New();
  auto f = MakeCompositor(scene, p);
  f->SetBackgroundTransform(identity);
  f->SetInpaintBackground(false);
  f->SetTissueShellMM(1.0); // one voxel
  f->Update();
  const CTImageType * out = f->GetOutput();
  const long          n = 60;
  auto                label = [&](long i, long j, long k) {
    return (i < 0 || j < 0 || k < 0 || i >= n || j >= n || k >= n) ? 0 : scene.Labels->GetPixel({ { i, j, k } });
  };
  size_t carried = 0, notCarried = 0;
  for (long k = 0; k + 12 < n; ++k)
    for (long j = 0; j < n; ++j)
      for (long i = 0; i < n; ++i)
      {
        if (label(i, j, k) != 0 || label(i, j, k + 12) != 0)
        {
          continue;
        }
        // The source voxel 12 higher: next to vertebra 21 (one 6-neighbour step), or at least 3 steps away.
        const long u = k + 12;
        const bool next = label(i - 1, j, u) == 21 || label(i + 1, j, u) == 21 || label(i, j - 1, u) == 21 ||
                          label(i, j + 1, u) == 21 || label(i, j, u - 1) == 21 || label(i, j, u + 1) == 21;
        bool far = true;
        for (long dk = -2; dk <= 2 && far; ++dk)
          for (long dj = -2; dj <= 2 && far; ++dj)
            for (long di = -2; di <= 2 && far; ++di)
              far = label(i + di, j + dj, u + dk) != 21;
        const float v = out->GetPixel({ { i, j, k } });
        if (next)
        {
          ASSERT_NEAR(v, 30.0f + static_cast<float>(u), 1e-3) << i << " " << j << " " << k;
          ++carried;
        }
        else if (far)
        {
          ASSERT_NEAR(v, 30.0f + static_cast<float>(k), 1e-3) << i << " " << j << " " << k;
          ++notCarried;
        }
      }
  EXPECT_GT(carried, 500u);
  EXPECT_GT(notCarried, 10000u);
  // Without the shell the same voxels show the background.
  f->SetTissueShellMM(0.0);
  f->Update();
  EXPECT_NEAR(f->GetOutput()->GetPixel({ { 17, 30, 21 } }), 30.0 + 21.0, 1e-3);
}

TEST(VertebraCompositingFilter, TheBackgroundFillsTheVertebraeWithTheSoftTissueAroundThem)
{
  auto scene = MakeScene();
  // Soft tissue of 10 + i HU (i: the x index), so each layer of the inpainting shows.
  SetSoftTissueRamp(scene, 10.0f, 0);
  // Vertebra 21 (CT z 31..45) shown 12 mm lower: its place above world z 33 is vacated.
  auto p = BlocksWithVertebra21Shifted(scene.Labels, 12.0);
  auto identity = RigidTransformType::New();
  auto f = MakeCompositor(scene, p);
  f->SetBackgroundTransform(identity);
  EXPECT_TRUE(f->GetInpaintBackground()); // the default
  f->Update();
  auto at = [&](long i, long j, long k) { return f->GetOutput()->GetPixel({ { i, j, k } }); };
  // Vertebra 21's x faces (i 18 and 42, inside in y and z): the first layer, the one known neighbour.
  EXPECT_NEAR(at(18, 30, 40), 27.0, 1e-4);
  EXPECT_NEAR(at(42, 30, 40), 53.0, 1e-4);
  // An edge voxel of its box: the mean of its three known neighbours (x 17: 27; y 19 and z 46: 28).
  EXPECT_NEAR(at(18, 20, 45), (27.0 + 28.0 + 28.0) / 3.0, 1e-4);
  // Inside: between the tissue on either side, rising with x; never the fill.
  EXPECT_GT(at(30, 30, 40), 27.0);
  EXPECT_LT(at(30, 30, 40), 53.0);
  EXPECT_LT(at(24, 30, 40), at(36, 30, 40));
  // Where vertebra 21's bone lies now (world z 19..33) it still wins the maximum.
  EXPECT_NEAR(at(30, 30, 25), scene.CT->GetPixel({ { 30, 30, 37 } }), 1e-3);
  // Without the inpainting the vacated place shows the fill.
  f->SetInpaintBackground(false);
  f->Update();
  EXPECT_NEAR(at(18, 30, 40), -42.0, 1e-6);
  EXPECT_NEAR(at(30, 30, 40), -42.0, 1e-6);
}

TEST(VertebraCompositingFilter, TheBackgroundSampledAtPrepareFollowsItsTransformWhenItChanges)
{
  // Prepare() samples the background once on the output grid; Composite()
  // reads that copy while the background transform is unchanged and samples
  // afresh once the transform has moved (the transform is read at every
  // Composite), giving what a filter prepared at the new pose gives.
  auto                     scene = MakeScene();
  auto                     p = BlocksWithVertebra21Shifted(scene.Labels, 6.0);
  const itk::SizeValueType n = scene.CT->GetBufferedRegion().GetNumberOfPixels();
  auto                     composite =
    [&](const itk::VertebraCompositingFilter * f, std::vector<float> & hu, std::vector<unsigned char> & ov) {
      hu.assign(n, 0.0f);
      ov.assign(n, 0);
      std::vector<const RigidTransformType *> t{ p->GetTransform(0), p->GetTransform(1) };
      f->Composite(t, hu.data(), ov.data(), itk::VertebraCompositingFilter::RowRangeFunctionType(), nullptr);
    };
  auto background = RigidTransformType::New();
  background->SetTranslation(Vec(1.5, 0.0, 3.0));
  auto f = MakeCompositor(scene, p);
  f->SetBackgroundTransform(background);
  f->Prepare();
  std::vector<float>         before, after, fresh;
  std::vector<unsigned char> ovBefore, ovAfter, ovFresh;
  composite(f, before, ovBefore);
  background->SetTranslation(Vec(-2.0, 0.5, -5.0));
  composite(f, after, ovAfter);
  auto moved = RigidTransformType::New();
  moved->SetTranslation(Vec(-2.0, 0.5, -5.0));
  auto g = MakeCompositor(scene, p);
  g->SetBackgroundTransform(moved);
  g->Prepare();
  composite(g, fresh, ovFresh);
  EXPECT_EQ(after, fresh);
  EXPECT_EQ(ovAfter, ovFresh);
  EXPECT_NE(before, after);
  EXPECT_NE(ovBefore, ovAfter); // the background's coverage moved with it
  // Back at the prepared pose: the prepared copy again, as before.
  background->SetTranslation(Vec(1.5, 0.0, 3.0));
  composite(f, after, ovAfter);
  EXPECT_EQ(after, before);
  EXPECT_EQ(ovAfter, ovBefore);
}

TEST(VertebraCompositingFilter, WithABackgroundTheOverlapIsItsCoverageAndTheBlocksBone)
{
  // An output grid reaching 10 mm beyond the CT's last slice (world z 40..69,
  // the CT ends at 59.5), the background at the identity, vertebra 21 moved
  // up by 20 mm: T_21(p) = p - (0, 0, 20). Beyond the CT, T_21 maps voxels
  // back into the CT (world z 60..79 -> CT 40..59) though only z 60..65 get
  // its bone (CT 40..45); the others are fill, no CT data. They must not
  // count as overlap, or the number of voxels LC2 is computed over (and
  // with it LC2) changes with the block poses: on the curved phantom that
  // scored the rigid pose above the true per-vertebra poses.
  auto scene = MakeScene();
  auto p = BlocksWithVertebra21Shifted(scene.Labels, -20.0);
  auto f = MakeCompositor(scene, p);
  SetUnitGrid(f, { { 60, 60, 30 } }, Pt(0, 0, 40));
  auto identity = RigidTransformType::New();
  f->SetBackgroundTransform(identity);
  f->Update();
  auto ov = [&](long i, long k) { return int(f->GetOverlapImage()->GetPixel({ { i, 30, k } })); };
  auto hu = [&](long i, long k) { return f->GetOutput()->GetPixel({ { i, 30, k } }); };
  EXPECT_EQ(ov(30, 10), 1); // world z 50: the background covers it
  EXPECT_EQ(ov(5, 19), 1);  // z 59: the CT's last slice
  for (long k = 20; k <= 25; ++k)
  {
    // z 60..65: vertebra 21's bone beyond the background's coverage: CT data.
    EXPECT_EQ(ov(30, k), 1) << k;
    EXPECT_NEAR(hu(30, k), scene.CT->GetPixel({ { 30, 30, k + 20 } }), 1e-3);
  }
  for (long k : { 26L, 27L, 29L })
  {
    // z 66, 67: inside 21's box (CT z <= 47) but not its bone; z 69: outside the box, inside the CT.
    EXPECT_EQ(ov(30, k), 0) << k;
    EXPECT_NEAR(hu(30, k), -42.0, 1e-6);
  }
  EXPECT_EQ(ov(5, 22), 0); // beside the vertebrae's boxes, beyond the CT
  // Without a background a voxel overlaps where any block maps it into the CT.
  f->SetBackgroundTransform(nullptr);
  f->Update();
  EXPECT_EQ(ov(30, 29), 1);
  EXPECT_EQ(ov(5, 22), 1);
}

TEST(VertebraPerturbation, MovesEachVertebraAndItsLabelsAndThePoseFollows)
{
  auto scene = MakeScene();
  // P_20: a whole-voxel shift (exact samples); P_21: 6 deg about z and a shift, about its centroid.
  const auto infos = itk::spinereg::ComputeLabelInfo(scene.Labels);
  ASSERT_EQ(infos.size(), 2u);
  auto p = Param::New();
  p->SetBlocks({ 20, 21 },
               { itk::spinereg::MakeRigidTransform(infos[0].Centroid, 0, 0, 0, 2.0, -1.0, 3.0),
                 itk::spinereg::MakeRigidTransform(infos[1].Centroid, 0, 0, 6.0 * kPi / 180.0, -1.0, 2.0, 0.0) });
  const auto out = itk::spinereg::PerturbVertebraeOnCTGrid(scene.CT, scene.Labels, p, 2);
  const auto one = itk::spinereg::PerturbVertebraeOnCTGrid(scene.CT, scene.Labels, p, 1);
  ASSERT_TRUE(out.CT && out.Labels);
  for (size_t v = 0; v < scene.CT->GetBufferedRegion().GetNumberOfPixels(); ++v)
  {
    ASSERT_EQ(out.CT->GetBufferPointer()[v], one.CT->GetBufferPointer()[v]); // any thread count
    ASSERT_EQ(out.Labels->GetBufferPointer()[v], one.Labels->GetBufferPointer()[v]);
  }
  // A vertebra's pose T (world -> CT) becomes P^-1 o T: the perturbed CT at T'(x) shows what the CT shows at T(x).
  auto       pose = itk::spinereg::MakeRigidTransform(Pt(30, 30, 30), 0.05, -0.03, 0.1, 4.0, -2.0, 1.0);
  const auto inverse = itk::spinereg::InvertRigid(pose);
  size_t     checked[2] = { 0, 0 }, labelled[2] = { 0, 0 };
  const auto size = scene.CT->GetBufferedRegion().GetSize();
  for (long k = 1; k + 1 < long(size[2]); ++k)
    for (long j = 1; j + 1 < long(size[1]); ++j)
      for (long i = 1; i + 1 < long(size[0]); ++i)
      {
        const CTImageType::IndexType idx = { { i, j, k } };
        const int                    l = scene.Labels->GetPixel(idx);
        if (l == 0)
        {
          continue;
        }
        bool interior = true; // two voxels from the vertebra's edge
        for (int d = 0; d < 3 && interior; ++d)
          for (int s : { -2, 2 })
          {
            auto nb = idx;
            nb[d] += s;
            interior =
              interior && scene.Labels->GetLargestPossibleRegion().IsInside(nb) && scene.Labels->GetPixel(nb) == l;
          }
        if (!interior)
        {
          continue;
        }
        const unsigned b = l == 20 ? 0u : 1u;
        PointType      ctPoint;
        scene.CT->TransformIndexToPhysicalPoint(idx, ctPoint);
        const PointType world = inverse->TransformPoint(ctPoint);
        const auto      moved = itk::spinereg::PerturbedVertebraPose(pose, p->GetTransform(b));
        const auto ci = out.CT->TransformPhysicalPointToContinuousIndex<double, double>(moved->TransformPoint(world));
        const CTImageType::IndexType near = { { std::lround(ci[0]), std::lround(ci[1]), std::lround(ci[2]) } };
        ASSERT_TRUE(out.Labels->GetLargestPossibleRegion().IsInside(near));
        labelled[b] += out.Labels->GetPixel(near) == l ? 1 : 0;
        if (b == 0)
        {
          // Whole-voxel shift: P^-1(p) is a voxel centre and the sample is exact.
          ASSERT_NEAR(ci[0], near[0], 1e-6);
          ASSERT_NEAR(out.CT->GetPixel(near), scene.CT->GetPixel(idx), 1e-3) << idx;
        }
        ++checked[b];
      }
  EXPECT_GT(checked[0], 1000u);
  EXPECT_GT(checked[1], 1000u);
  EXPECT_EQ(labelled[0], checked[0]);
  EXPECT_EQ(labelled[1], checked[1]);
  // Soft tissue stays; the label counts are kept (up to the rotation's nearest-neighbour rounding).
  EXPECT_NEAR(out.CT->GetPixel({ { 5, 5, 5 } }), 30.0, 1e-6);
  const auto moved = itk::spinereg::ComputeLabelInfo(out.Labels);
  ASSERT_EQ(moved.size(), 2u);
  EXPECT_EQ(moved[0].NumberOfVoxels, infos[0].NumberOfVoxels);
  EXPECT_NEAR(double(moved[1].NumberOfVoxels) / infos[1].NumberOfVoxels, 1.0, 0.03);
  // The centroid of vertebra 20 moved by P^-1: -(2, -1, 3) mm.
  EXPECT_NEAR(moved[0].Centroid[0] - infos[0].Centroid[0], -2.0, 1e-6);
  EXPECT_NEAR(moved[0].Centroid[1] - infos[0].Centroid[1], 1.0, 1e-6);
  EXPECT_NEAR(moved[0].Centroid[2] - infos[0].Centroid[2], -3.0, 1e-6);
  // Bad input.
  auto missing = Param::New();
  missing->SetBlocks({ 20, 33 }, { RigidTransformType::New(), RigidTransformType::New() });
  EXPECT_THROW(itk::spinereg::PerturbVertebraeOnCTGrid(scene.CT, scene.Labels, missing, 1), itk::ExceptionObject);
  EXPECT_THROW(itk::spinereg::PerturbVertebraeOnCTGrid(scene.CT, nullptr, p, 1), itk::ExceptionObject);
}

// ---------------------------------------------------------------- metrics

namespace
{
/** A synthetic ultrasound: the simulation of `ct` on a 50^3 grid inside it, plus mapped CT, plus noise. */
UltrasoundImageType::Pointer
MakeUltrasound(const CTImageType * ct, unsigned seed = 3)
{
  auto                            grid = UltrasoundImageType::New();
  UltrasoundImageType::RegionType region;
  UltrasoundImageType::SizeType   size = { { 50, 50, 50 } };
  region.SetSize(size);
  grid->SetRegions(region);
  grid->SetOrigin(Pt(5, 5, 2));
  grid->Allocate();
  auto f = itk::UltrasoundSimulationFilter::New();
  f->SetInput(ct);
  f->SetReferenceImage(grid);
  f->SetBeamDirection(Vec(0, 0, 1));
  f->Update();
  std::mt19937                     rng(seed);
  std::normal_distribution<double> n(0.0, 0.02);
  const float *                    r = f->GetReflectionOutput()->GetBufferPointer();
  const float *                    m = f->GetMappedCTOutput()->GetBufferPointer();
  const unsigned char *            c = f->GetLabelOutput()->GetBufferPointer();
  float *                          u = grid->GetBufferPointer();
  for (size_t v = 0; v < region.GetNumberOfPixels(); ++v)
  {
    double x = 0.8 * r[v] + 0.0003 * m[v] + 0.5;
    if (c[v] == itk::spinereg::UltrasoundOccluded)
    {
      x = 0.1;
    }
    else if (c[v] == itk::spinereg::UltrasoundBoneInterface)
    {
      x = 1.5;
    }
    u[v] = static_cast<float>(x + n(rng));
  }
  return grid;
}

/** The rigid LC2 metric of the whole scene CT at `pose` (beam +z, 5 % overlap),
 * to compare the groupwise metric with. */
itk::LC2Metric::Pointer
MakeRigidLC2AtPose(const Scene & scene, const itk::spinereg::UltrasoundImageType * us, const RigidTransformType * pose)
{
  auto rigid = itk::LC2Metric::New();
  rigid->SetFixedImage(us);
  rigid->SetMovingImage(scene.CT);
  auto t = RigidTransformType::New();
  t->SetFixedParameters(pose->GetFixedParameters());
  t->SetParameters(pose->GetParameters());
  rigid->SetMovingTransform(t);
  rigid->SetBeamDirection(Vec(0, 0, 1));
  rigid->SetMinimumOverlapFraction(0.05);
  return rigid;
}

itk::GroupwiseLC2Metric::Pointer
MakeGroupwiseMetric(const Scene &                             s,
                    const UltrasoundImageType *               us,
                    Param *                                   p,
                    const itk::spinereg::RigidTransformType * background = nullptr)
{
  auto m = itk::GroupwiseLC2Metric::New();
  m->SetBackgroundTransform(background);
  m->SetFixedImage(us);
  m->SetMovingImage(s.CT);
  m->SetLabelImage(s.Labels);
  m->SetParameterization(p);
  m->SetBeamDirection(Vec(0, 0, 1));
  m->SetEvaluationShrinkFactor(1);
  m->SetMinimumOverlapFraction(0.05);
  m->SetAutomaticFillValue(false);
  m->SetFillValue(30.0);
  m->SetFitBoneInterfaceValue(false); // as LC2Metric's default: bone voxels take max U
  m->Initialize();
  return m;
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
  auto truth = IdentityBlocks(scene.Labels);
  auto q = truth->GetParameters();
  q[6 + 3] = 2.0;
  q[6 + 5] = -1.5;
  q[6 + 1] = 0.04;
  truth->SetParameters(q);
  auto         moved = MakeGroupwiseMetric(scene, us, truth)->ComputeComposite();
  auto         us2 = MakeUltrasound(moved, 4);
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
  auto truth = IdentityBlocks(scene.Labels);
  auto q = truth->GetParameters();
  q[6 + 3] = 2.0;
  q[6 + 5] = -1.5;
  q[6 + 1] = 0.04;
  truth->SetParameters(q);
  auto moved = MakeGroupwiseMetric(scene, us, truth)->ComputeComposite();
  auto us2 = MakeUltrasound(moved, 4);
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
  auto truth = IdentityBlocks(scene.Labels);
  auto q = truth->GetParameters();
  q[6 + 3] = 2.0;
  q[6 + 5] = -1.5;
  q[6 + 1] = 0.04;
  truth->SetParameters(q);
  auto   moved = MakeGroupwiseMetric(scene, us, truth)->ComputeComposite();
  auto   us2 = MakeUltrasound(moved, 4);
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
  auto                                                  us = MakeUltrasound(scene.CT, 9);
  itk::spinereg::UltrasoundGroupwiseRegistrationOptions o;
  o.RigidInitialization = false;
  o.SoftTissueBackground = false;
  o.Sigma = 0.0;
  o.ShrinkFactors = { 1, 1 };
  o.EvaluationsPerLevel = { 24 };
  o.RunsPerLevel = { 1 };
  o.InitialSigmaMM = 0.001;
  o.InitialSigmaDegrees = 0.001;
  o.MinimumOverlapFraction = 0.05;
  o.MaximumNumberOfThreads = 2;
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
  itk::spinereg::UltrasoundGroupwiseRegistrationOptions o;
  o.RigidInitialization = false;
  o.SoftTissueBackground = false;
  o.Sigma = 0.5;
  o.SigmaScalePerLevel = { 1.0 };
  o.ShrinkFactors = { 1 };
  o.EvaluationsPerLevel = { 120 };
  o.InitialSigmaMM = 1.5;
  o.InitialSigmaDegrees = 1.5;
  o.MinimumOverlapFraction = 0.05;
  o.DepthCheckShiftsMM.clear();
  o.Seed = 5;
  o.MaximumNumberOfThreads = 2;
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
  auto scene = MakeScene();
  Smooth(scene.CT);
  auto truth = IdentityBlocks(scene.Labels);
  auto q = truth->GetParameters();
  q[6 + 3] = 1.5;
  q[6 + 5] = -2.0;
  q[6 + 0] = 0.03;
  truth->SetParameters(q);
  auto us = MakeUltrasound(MakeGroupwiseMetric(scene, MakeUltrasound(scene.CT), truth)->ComputeComposite(), 9);
  itk::spinereg::UltrasoundGroupwiseRegistrationOptions o;
  o.RigidInitialization = false;
  // This scene's ultrasound is made from the box compositing (each box's soft tissue moves with its
  // vertebra); the soft-tissue background is tested with the compositing filter and on the phantom.
  o.SoftTissueBackground = false;
  o.Sigma = 0.0;
  o.ShrinkFactors = { 1 };
  o.EvaluationsPerLevel = { 600 };
  o.InitialSigmaMM = 0.7;
  o.InitialSigmaDegrees = 0.7;
  o.MinimumOverlapFraction = 0.05;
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
