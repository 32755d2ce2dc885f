/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkGroupwiseTestHelpers.h"


using namespace groupwise_test;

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
  // A lumbar 1..5 label map: "L2-L3" is the pair of labels 2 and 3.
  {
    std::ofstream o(file);
    o << R"({"levels": {"L2-L3": {"diagonal": [7, 7, 70, 700, 700, 7000]}, "L4-L5": [1, 1, 1, 1, 1, 1]}})";
  }
  const auto lumbar = Term::ReadStiffnessFile(file, { 3, 2, 4 });
  ASSERT_EQ(lumbar.size(), 2u);
  EXPECT_NEAR(lumbar[0](2, 2), 70.0, 1e-12);
  EXPECT_NEAR(lumbar[1](2, 2), Term::GetDefaultStiffness()(2, 2), 1e-12); // L3-L4: the default
  // A key that names no vertebrae, and levels none of which is a registered pair: errors, not the default.
  for (const char * levels :
       { R"({"L2_L3": [1, 1, 1, 1, 1, 1]})", R"({"L2-X3": [1, 1, 1, 1, 1, 1]})", R"({"T1-T2": [1, 1, 1, 1, 1, 1]})" })
  {
    {
      std::ofstream o(file);
      o << R"({"levels": )" << levels << "}";
    }
    EXPECT_THROW(Term::ReadStiffnessFile(file, { 21, 22, 23 }), itk::ExceptionObject) << levels;
  }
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
