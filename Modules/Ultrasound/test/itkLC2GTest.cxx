/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkUltrasoundTestHelpers.h"

#include <Eigen/Dense>

#include <array>

using namespace ultrasound_test;

// --- LC2 ----------------------------------------------------------------------------

TEST(LC2, ExactLinearCombinationGivesOneAndRecoversCoefficients)
{
  std::mt19937                           rng(7);
  std::uniform_real_distribution<double> up(-1500.0, 100.0), ur(0.0, 1.0);
  for (const auto & abg :
       std::vector<std::array<double, 3>>{ { 0.05, 80.0, 120.0 }, { -0.2, 3.0, -7.0 }, { 1e-3, -40.0, 0.5 } })
  {
    itk::spinereg::LC2Moments m;
    double                    uMax = -1e300;
    std::vector<double>       us;
    for (int i = 0; i < 2000; ++i)
    {
      const double p = up(rng), r = ur(rng);
      const double u = abg[0] * p + abg[1] * r + abg[2];
      m.AddFit(p, r, u);
      uMax = std::max(uMax, u);
    }
    const double psi = 3.25;
    for (int i = 0; i < 300; ++i)
    {
      m.AddOccluded(psi);
    }
    for (int i = 0; i < 50; ++i)
    {
      m.AddBone(uMax + 1.0);
    }
    const auto res = itk::spinereg::ComputeLC2FromMoments(m, uMax + 1.0);
    ASSERT_TRUE(res.Valid);
    EXPECT_NEAR(res.LC2, 1.0, 1e-9);
    EXPECT_NEAR(res.Alpha, abg[0], 1e-7 * std::max(1.0, std::abs(abg[0])));
    EXPECT_NEAR(res.Beta, abg[1], 1e-6 * std::max(1.0, std::abs(abg[1])));
    EXPECT_NEAR(res.Gamma, abg[2], 1e-5 * std::max(1.0, std::abs(abg[2])));
    EXPECT_NEAR(res.Psi, psi, 1e-12);
    EXPECT_EQ(res.Rank, 3);
  }
}

TEST(LC2, KnownLeastSquaresSolutionWithNoise)
{
  // Against an independent solve of the same problem.
  std::mt19937                       rng(3);
  std::normal_distribution<double>   n(0.0, 1.0);
  itk::spinereg::LC2Moments          m;
  std::vector<std::array<double, 3>> rows;
  std::vector<double>                u;
  for (int i = 0; i < 500; ++i)
  {
    const double p = 100.0 * n(rng) - 1400.0, r = std::abs(n(rng));
    const double v = 0.1 * p + 20.0 * r + 150.0 + 5.0 * n(rng);
    m.AddFit(p, r, v);
    rows.push_back({ p, r, 1.0 });
    u.push_back(v);
  }
  // Normal equations by hand (long double).
  long double A[3][3] = {}, b[3] = {};
  for (size_t i = 0; i < rows.size(); ++i)
  {
    for (int a = 0; a < 3; ++a)
    {
      b[a] += rows[i][a] * u[i];
      for (int c = 0; c < 3; ++c)
      {
        A[a][c] += rows[i][a] * rows[i][c];
      }
    }
  }
  // Cramer's rule.
  auto det3 = [](long double M[3][3]) {
    return M[0][0] * (M[1][1] * M[2][2] - M[1][2] * M[2][1]) - M[0][1] * (M[1][0] * M[2][2] - M[1][2] * M[2][0]) +
           M[0][2] * (M[1][0] * M[2][1] - M[1][1] * M[2][0]);
  };
  const long double D = det3(A);
  double            x[3];
  for (int c = 0; c < 3; ++c)
  {
    long double Mc[3][3];
    for (int a = 0; a < 3; ++a)
      for (int e = 0; e < 3; ++e)
        Mc[a][e] = (e == c) ? b[a] : A[a][e];
    x[c] = static_cast<double>(det3(Mc) / D);
  }
  double sse = 0.0, mean = 0.0;
  for (size_t i = 0; i < u.size(); ++i)
  {
    const double r = u[i] - (x[0] * rows[i][0] + x[1] * rows[i][1] + x[2]);
    sse += r * r;
    mean += u[i];
  }
  mean /= u.size();
  double var = 0.0;
  for (double v : u)
    var += (v - mean) * (v - mean);
  var /= u.size();
  const auto res = itk::spinereg::ComputeLC2FromMoments(m, 0.0);
  EXPECT_NEAR(res.Alpha, x[0], 1e-8);
  EXPECT_NEAR(res.Beta, x[1], 1e-6);
  EXPECT_NEAR(res.Gamma, x[2], 1e-5);
  EXPECT_NEAR(res.LC2, 1.0 - sse / (u.size() * var), 1e-9);
  EXPECT_LT(res.LC2, 0.99);
  EXPECT_GT(res.LC2, 0.5);
}

TEST(LC2, SingularSystemsAreGuarded)
{
  // p constant on the fit voxels: alpha is not identifiable; no NaN, LC2 still exact.
  itk::spinereg::LC2Moments m;
  for (int i = 0; i < 100; ++i)
  {
    const double r = (i % 10) / 10.0;
    m.AddFit(-1429.0, r, 5.0 * r + 2.0);
  }
  auto res = itk::spinereg::ComputeLC2FromMoments(m, 0.0);
  ASSERT_TRUE(res.Valid);
  EXPECT_EQ(res.Rank, 2);
  EXPECT_NEAR(res.LC2, 1.0, 1e-9);
  EXPECT_TRUE(std::isfinite(res.Alpha) && std::isfinite(res.Beta) && std::isfinite(res.Gamma));
  // Everything constant: Var U = 0 -> invalid, LC2 = 0, no NaN.
  itk::spinereg::LC2Moments c;
  for (int i = 0; i < 10; ++i)
    c.AddFit(1.0, 2.0, 3.0);
  res = itk::spinereg::ComputeLC2FromMoments(c, 3.0);
  EXPECT_FALSE(res.Valid);
  EXPECT_EQ(res.LC2, 0.0);
  // Nothing at all.
  res = itk::spinereg::ComputeLC2FromMoments(itk::spinereg::LC2Moments(), 1.0);
  EXPECT_FALSE(res.Valid);
}

TEST(LC2Metric, OneForTheExactSimulationInvariantToScaleAndOffsetDropsWithMisalignment)
{
  auto             scene = MakeSpineScene();
  auto             grid = MakeUltrasoundGrid(60, 70, 50, 15, 15, 5);
  auto             t = itk::Euler3DTransform<double>::New();
  const VectorType beam = Vec(0, 0, 1);
  auto             us = ExactUltrasound(scene.CT, grid, t, beam);
  auto             m = MakeMetric(scene.CT, us, t, beam);
  EXPECT_NEAR(m->GetValue(), -1.0, 1e-5);
  EXPECT_NEAR(m->GetLastResult().Alpha, 0.04, 1e-4);
  EXPECT_NEAR(m->GetLastResult().Beta, 90.0, 1e-2);
  EXPECT_NEAR(m->GetLastResult().Psi, 12.0, 1e-4);
  const double aligned = m->GetValue();

  // Scale and offset of U do not matter.
  auto us2 =
    ExactUltrasound(scene.CT, grid, t, beam, 0.04 * 3, 90.0 * 3, 110.0 * 3 - 50, 12.0 * 3 - 50, 400.0 * 3 - 50);
  auto m2 = MakeMetric(scene.CT, us2, t, beam);
  EXPECT_NEAR(m2->GetValue(), aligned, 1e-5);

  // Misalignment: LC2 falls, more with more motion.
  auto   t1 = itk::Euler3DTransform<double>::New();
  double previous = aligned;
  for (double mm : { 1.0, 3.0, 6.0 })
  {
    t1->SetTranslation(Vec(mm, 0.0, 0.5 * mm));
    auto         m3 = MakeMetric(scene.CT, us, t1, beam);
    const double v = m3->GetValue();
    EXPECT_GT(v, previous + 1e-3) << mm;
    previous = v;
  }
  t1->SetTranslation(Vec(0, 0, 0));
  t1->SetRotation(0.0, 0.1, 0.0);
  auto m4 = MakeMetric(scene.CT, us, t1, beam);
  EXPECT_GT(m4->GetValue(), aligned + 0.02);
}

TEST(LC2Metric, CoarseGridPatchWiseMaskAndClone)
{
  auto             scene = MakeSpineScene();
  auto             grid = MakeUltrasoundGrid(60, 70, 50, 15, 15, 5);
  auto             t = itk::Euler3DTransform<double>::New();
  const VectorType beam = Vec(0, 0, 1);
  auto             us = ExactUltrasound(scene.CT, grid, t, beam);
  auto             m = itk::LC2Metric::New();
  m->SetFixedImage(us);
  m->SetMovingImage(scene.CT);
  m->SetMovingTransform(t);
  m->SetBeamDirection(beam);
  m->SetUsePatchLC2(true);
  m->SetPatchRadius(2);
  m->Initialize();
  const double patchAligned = m->GetValue();
  EXPECT_LT(patchAligned, -0.9);
  auto t1 = itk::Euler3DTransform<double>::New();
  t1->SetTranslation(Vec(3, 0, 1.5));
  m->SetMovingTransform(t1);
  EXPECT_GT(m->GetValue(), patchAligned + 0.05);

  // Coarse grid: still best at the true pose.
  auto mc = itk::LC2Metric::New();
  mc->SetFixedImage(us);
  mc->SetMovingImage(scene.CT);
  mc->SetMovingTransform(t);
  mc->SetBeamDirection(beam);
  mc->SetEvaluationShrinkFactor(2);
  mc->Initialize();
  const double coarseAligned = mc->GetValue();
  mc->SetMovingTransform(t1);
  EXPECT_GT(mc->GetValue(), coarseAligned + 0.01);
  EXPECT_EQ(mc->GetEvaluationUltrasound()->GetLargestPossibleRegion().GetSize()[0], 30u);

  // A mask restricts the voxels: half the volume.
  auto mask = MakeImage<itk::spinereg::UltrasoundMaskImageType>(60, 70, 50, 1.0, 0);
  mask->SetOrigin(grid->GetOrigin());
  for (itk::ImageRegionIteratorWithIndex<itk::spinereg::UltrasoundMaskImageType> it(mask, mask->GetBufferedRegion());
       !it.IsAtEnd();
       ++it)
  {
    it.Set(it.GetIndex()[0] < 30 ? 1 : 0);
  }
  auto mm = itk::LC2Metric::New();
  mm->SetFixedImage(us);
  mm->SetMovingImage(scene.CT);
  mm->SetMovingTransform(t);
  mm->SetBeamDirection(beam);
  mm->SetFixedImageMask(mask);
  mm->Initialize();
  EXPECT_NEAR(mm->GetValue(), -1.0, 1e-5);
  EXPECT_NEAR(mm->GetLastResult().NumberOfVoxels, 30.0 * 70 * 50, 0.5);

  // Clones evaluate independently and identically.
  t->SetTranslation(Vec(1.0, -2.0, 0.5));
  const double            v0 = mm->GetValue();
  itk::LC2Metric::Pointer clone = mm->Clone();
  ASSERT_NE(clone, nullptr);
  EXPECT_EQ(clone->GetValue(), v0);
  EXPECT_NE(clone->GetMovingTransform(), mm->GetMovingTransform());

  {
    itk::LC2Metric::ParametersType p = clone->GetParameters();
    p[3] += 2.0;
    clone->SetParameters(p);
    EXPECT_NE(clone->GetValue(), v0);
    EXPECT_EQ(mm->GetValue(), v0);
  }
}

TEST(LC2Metric, DerivativePointsDownhill)
{
  auto             scene = MakeSpineScene();
  auto             grid = MakeUltrasoundGrid(60, 70, 50, 15, 15, 5);
  auto             t0 = itk::Euler3DTransform<double>::New();
  const VectorType beam = Vec(0, 0, 1);
  auto             us = ExactUltrasound(scene.CT, grid, t0, beam);
  auto             t = itk::Euler3DTransform<double>::New();
  t->SetTranslation(Vec(2.0, 0.0, 0.0));
  auto m = MakeMetric(scene.CT, us, t, beam);
  m->SetFiniteDifferenceStep(0.5);
  itk::LC2Metric::DerivativeType d;
  double                         v;
  m->GetValueAndDerivative(v, d);
  ASSERT_EQ(d.size(), 6u);
  EXPECT_LT(d[3], 0.0); // moving back towards x = 0 improves
  // Half a millimetre along the derivative's x component lowers the value.
  itk::LC2Metric::DerivativeType step(6);
  step.Fill(0.0);
  step[3] = d[3];
  m->UpdateTransformParameters(step, 0.5 / std::abs(d[3]));
  EXPECT_NEAR(m->GetParameters()[3], 1.5, 1e-9);
  EXPECT_LT(m->GetValue(), v);
}

TEST(LC2Metric, BadInput)
{
  auto             scene = MakeSpineScene();
  auto             grid = MakeUltrasoundGrid(30, 30, 30, 20, 20, 10);
  auto             t = itk::Euler3DTransform<double>::New();
  const VectorType beam = Vec(0, 0, 1);
  auto             us = ExactUltrasound(scene.CT, grid, t, beam);
  // No overlap at the initial pose.
  auto far = itk::Euler3DTransform<double>::New();
  far->SetTranslation(Vec(500, 0, 0));
  EXPECT_THROW(MakeMetric(scene.CT, us, far, beam), itk::ExceptionObject);
  // Constant ultrasound.
  auto flat = MakeImage<UltrasoundImageType>(30, 30, 30, 1.0, 77.0f);
  flat->SetOrigin(grid->GetOrigin());
  EXPECT_THROW(MakeMetric(scene.CT, flat, t, beam), itk::ExceptionObject);
  // Zero beam direction.
  EXPECT_THROW(MakeMetric(scene.CT, us, t, Vec(0, 0, 0)), itk::ExceptionObject);
  // A CT without bone.
  auto soft = MakeImage<CTImageType>(60, 60, 60, 1.0, 40.0f);
  EXPECT_THROW(MakeMetric(soft, us, t, beam), itk::ExceptionObject);
  // NaN in the ultrasound.
  auto nan = ExactUltrasound(scene.CT, grid, t, beam);
  nan->SetPixel({ { 3, 3, 3 } }, std::nanf(""));
  EXPECT_THROW(MakeMetric(scene.CT, nan, t, beam), itk::ExceptionObject);
  // During optimisation, leaving the CT gives NoOverlapValue rather than NaN or a throw.
  auto m = MakeMetric(scene.CT, us, t, beam);
  t->SetTranslation(Vec(800, 0, 0));
  EXPECT_EQ(m->GetValue(), m->GetNoOverlapValue());
  EXPECT_TRUE(m->GetLastEvaluationHadNoOverlap());
}

TEST(LC2Metric, FittedBoneValueIsExactWhereMaxUIsNot)
{
  // Bone-interface voxels at 90 while max U is the bright tissue elsewhere: with
  // f = max U (Gill 2009) LC2 < 1; with the bone value fitted (its mean U) the
  // exact simulation gives LC2 = 1 again.
  auto scene = MakeSpineScene();
  auto grid = MakeUltrasoundGrid(60, 70, 50, 15, 15, 5);
  auto identity = itk::Euler3DTransform<double>::New();
  auto us = ExactUltrasound(scene.CT, grid, identity, Vec(0, 0, 1), 0.05, 120.0, 140.0, 12.0, 90.0);
  auto m = MakeMetric(scene.CT, us, identity, Vec(0, 0, 1));
  ASSERT_GT(m->GetUltrasoundMaximum(), 95.0);
  const double withMax = -m->GetValue();
  m->SetFitBoneInterfaceValue(true);
  const double fitted = -m->GetValue();
  EXPECT_LT(withMax, 0.99);
  EXPECT_NEAR(fitted, 1.0, 1e-6);
  // Misalignment still costs with the fitted value.
  auto p = identity->GetParameters();
  p[4] += 3.0;
  identity->SetParameters(p);
  EXPECT_LT(-m->GetValue(), fitted - 0.05);
  // Clones keep the setting.
  itk::LC2Metric::Pointer c = m->Clone();
  EXPECT_TRUE(c->GetFitBoneInterfaceValue());
}

namespace
{
/** A reference for IntensityGradientPatchLC2: every lattice patch fitted on
 * its own by a dense least-squares solve (no running sums), as the class
 * documents it. */
double
BruteForceIntensityGradientPatchLC2(const std::vector<float> &               hu,
                                    const std::vector<float> &               u,
                                    const std::vector<unsigned char> &       mask,
                                    const long                               n[3],
                                    const double                             spacing[3],
                                    const double                             beam[3],
                                    bool                                     withBeam,
                                    long                                     r,
                                    long                                     s,
                                    const std::vector<std::array<long, 3>> & echo = {},
                                    const std::vector<unsigned char> *       centres = nullptr)
{
  const long st[3] = { 1, n[0], n[0] * n[1] };
  auto       gradient = [&](long v, const long i[3], double g[3]) {
    for (unsigned d = 0; d < 3; ++d)
    {
      const long   dn = i[d] > 0 ? st[d] : 0, up = i[d] + 1 < n[d] ? st[d] : 0;
      const double h = (dn && up) ? 0.5 : 1.0;
      g[d] = h * (double(hu[v + up]) - double(hu[v - dn])) / spacing[d];
    }
  };
  // The beam-facing gradient; 0 outside the field of view.
  auto along = [&](const long i[3]) {
    const long v = i[0] + n[0] * (i[1] + n[1] * i[2]);
    if (!mask[v])
    {
      return 0.0;
    }
    double g[3];
    gradient(v, i, g);
    return std::max(0.0, beam[0] * g[0] + beam[1] * g[1] + beam[2] * g[2]);
  };
  auto features = [&](long v, const long i[3]) {
    double g[3];
    gradient(v, i, g);
    std::vector<double> f{ hu[v], std::sqrt(g[0] * g[0] + g[1] * g[1] + g[2] * g[2]) };
    if (withBeam)
    {
      f.push_back(along(i));
    }
    if (!echo.empty())
    {
      // The bone echo: the beam-facing gradient summed over the voxels above.
      double tail = 0.0;
      for (const auto & o : echo)
      {
        const long j[3] = { i[0] - o[0], i[1] - o[1], i[2] - o[2] };
        if (j[0] >= 0 && j[0] < n[0] && j[1] >= 0 && j[1] < n[1] && j[2] >= 0 && j[2] < n[2])
        {
          tail += along(j);
        }
      }
      f.push_back(tail);
    }
    return f;
  };
  double       acc = 0.0, wsum = 0.0;
  const double window = std::pow(2.0 * r + 1.0, 3);
  for (long c2 = 0; c2 < n[2]; c2 += s)
    for (long c1 = 0; c1 < n[1]; c1 += s)
      for (long c0 = 0; c0 < n[0]; c0 += s)
      {
        if (centres && !(*centres)[c0 + n[0] * (c1 + n[1] * c2)])
        {
          continue;
        }
        std::vector<std::vector<double>> rows;
        std::vector<double>              us;
        for (long k = std::max(0L, c2 - r); k <= std::min(n[2] - 1, c2 + r); ++k)
          for (long j = std::max(0L, c1 - r); j <= std::min(n[1] - 1, c1 + r); ++j)
            for (long i = std::max(0L, c0 - r); i <= std::min(n[0] - 1, c0 + r); ++i)
            {
              const long v = i + n[0] * (j + n[1] * k);
              if (mask[v])
              {
                const long idx[3] = { i, j, k };
                rows.push_back(features(v, idx));
                us.push_back(u[v]);
              }
            }
        if (rows.size() < 0.5 * window)
        {
          continue;
        }
        const size_t    m = rows.size(), p = rows[0].size() + 1;
        Eigen::MatrixXd X(m, p);
        Eigen::VectorXd y(m);
        for (size_t a = 0; a < m; ++a)
        {
          for (size_t b = 0; b + 1 < p; ++b)
          {
            X(a, b) = rows[a][b];
          }
          X(a, p - 1) = 1.0;
          y(a) = us[a];
        }
        const double sst = (y.array() - y.mean()).square().sum();
        if (!(sst > 0.0))
        {
          continue;
        }
        const Eigen::VectorXd beta = X.completeOrthogonalDecomposition().solve(y);
        const double          lc2 = 1.0 - (y - X * beta).squaredNorm() / sst;
        const double          w = std::sqrt(sst / m);
        acc += w * lc2;
        wsum += w;
      }
  return acc / wsum;
}
/** A grid of n voxels for the patch tests: HU an oblique "bone" slab plus
 * noise, U noise plus a trend along z (plus uFromHU times HU), the field of
 * view a slanted half of the grid. */
struct SlabGrid
{
  std::vector<float>         HU, U;
  std::vector<unsigned char> Mask;
};
SlabGrid
MakeSlabGrid(const long n[3], unsigned seed, float uFromHU = 0.0f)
{
  const size_t nv = static_cast<size_t>(n[0] * n[1] * n[2]);
  SlabGrid     grid{ std::vector<float>(nv), std::vector<float>(nv), std::vector<unsigned char>(nv, 0) };
  std::mt19937 rng(seed);
  std::normal_distribution<float> g(0.0f, 1.0f);
  for (long k = 0; k < n[2]; ++k)
    for (long j = 0; j < n[1]; ++j)
      for (long i = 0; i < n[0]; ++i)
      {
        const size_t v = static_cast<size_t>(i + n[0] * (j + n[1] * k));
        grid.HU[v] = 800.0f * (std::sin(0.3f * i + 0.2f * j) > 0.3f ? 1.0f : 0.0f) + 20.0f * g(rng);
        grid.U[v] = 50.0f + 2.0f * k + 10.0f * g(rng) + uFromHU * grid.HU[v];
        grid.Mask[v] = (i + 2 * j + k > 20) ? 1 : 0;
      }
  return grid;
}
} // namespace

TEST(IntensityGradientPatchLC2, EqualsAPatchByPatchLeastSquaresFitForAnyThreadCount)
{
  const long                 n[3] = { 23, 19, 17 };
  const double               spacing[3] = { 1.5, 1.0, 2.0 };
  const double               G[9] = { 1 / 1.5, 0, 0, 0, 1.0, 0, 0, 0, 0.5 };
  const double               beam[3] = { 0.0, 0.6, 0.8 };
  const size_t               nv = static_cast<size_t>(n[0] * n[1] * n[2]);
  const auto                 grid = MakeSlabGrid(n, 7);
  const std::vector<float> & hu = grid.HU;
  const std::vector<float> & u = grid.U;
  const auto &               mask = grid.Mask;
  for (const bool withBeam : { false, true })
  {
    itk::spinereg::IntensityGradientPatchLC2 lc2;
    lc2.Prepare(n, G, u, mask, 2, 3);
    lc2.SetGradientFeatures(withBeam ? itk::spinereg::IntensityGradientPatchLC2::GradientFeatures::MagnitudeAndBeam
                                     : itk::spinereg::IntensityGradientPatchLC2::GradientFeatures::Magnitude,
                            beam);
    ASSERT_GT(lc2.GetNumberOfPatches(), 20u);
    auto one = itk::MultiThreaderBase::New();
    one->SetMaximumNumberOfThreads(1);
    one->SetNumberOfWorkUnits(1);
    auto four = itk::MultiThreaderBase::New();
    four->SetMaximumNumberOfThreads(4);
    four->SetNumberOfWorkUnits(4);
    const double a = lc2.Evaluate(hu.data(), one);
    const double b = lc2.Evaluate(hu.data(), four);
    EXPECT_EQ(a, b) << "the value must not depend on the number of threads";
    const double ref = BruteForceIntensityGradientPatchLC2(hu, u, mask, n, spacing, beam, withBeam, 2, 3);
    EXPECT_NEAR(a, ref, 1e-6) << "with the beam feature: " << withBeam;
    EXPECT_GT(a, 0.0);
    EXPECT_LT(a, 0.5); // U is mostly noise here

    // The bone-echo feature of 3.5 mm: the beam (0, 0.6, 0.8) is (0, 0.6, 0.4) voxels per mm
    // here, a step is 1 / 0.6 mm, so 2 steps: (0, 1, 1) and (0, 2, 1) voxels above.
    lc2.SetGradientFeatures(withBeam ? itk::spinereg::IntensityGradientPatchLC2::GradientFeatures::MagnitudeAndBeam
                                     : itk::spinereg::IntensityGradientPatchLC2::GradientFeatures::Magnitude,
                            beam,
                            3.5);
    const std::vector<std::array<long, 3>> echo{ { 0, 1, 1 }, { 0, 2, 1 } };
    EXPECT_EQ(lc2.GetEchoOffsets(), echo);
    const double e1 = lc2.Evaluate(hu.data(), one), e4 = lc2.Evaluate(hu.data(), four);
    EXPECT_EQ(e1, e4) << "the value must not depend on the number of threads";
    EXPECT_NEAR(e1, BruteForceIntensityGradientPatchLC2(hu, u, mask, n, spacing, beam, withBeam, 2, 3, echo), 1e-6)
      << "with the echo feature, with the beam feature: " << withBeam;
    EXPECT_GT(e1, a); // one more feature explains at least as much in every patch
    // Restricted to the patches centred at x < 12: only their windows' voxels are made, the value is theirs.
    std::vector<unsigned char> centres(nv, 0);
    for (size_t v = 0; v < nv; ++v)
    {
      centres[v] = static_cast<long>(v) % n[0] < 12 ? 1 : 0;
    }
    lc2.RestrictPatches(centres);
    EXPECT_NEAR(lc2.Evaluate(hu.data(), four),
                BruteForceIntensityGradientPatchLC2(hu, u, mask, n, spacing, beam, withBeam, 2, 3, echo, &centres),
                1e-6)
      << "restricted, with the beam feature: " << withBeam;
    EXPECT_THROW(
      lc2.SetGradientFeatures(itk::spinereg::IntensityGradientPatchLC2::GradientFeatures::Magnitude, beam, -1.0),
      itk::ExceptionObject);

    // U an exact combination of the features (plus a constant): every patch explains all of it.
    std::vector<float> exact(nv);
    for (long k = 0; k < n[2]; ++k)
      for (long j = 0; j < n[1]; ++j)
        for (long i = 0; i < n[0]; ++i)
        {
          const long v = i + n[0] * (j + n[1] * k);
          const long st[3] = { 1, n[0], n[0] * n[1] };
          const long idx[3] = { i, j, k };
          double     gr[3];
          for (unsigned d = 0; d < 3; ++d)
          {
            const long   dn = idx[d] > 0 ? st[d] : 0, up = idx[d] + 1 < n[d] ? st[d] : 0;
            const double h = (dn && up) ? 0.5 : 1.0;
            gr[d] = h * (double(hu[v + up]) - double(hu[v - dn])) / spacing[d];
          }
          const double mag = std::sqrt(gr[0] * gr[0] + gr[1] * gr[1] + gr[2] * gr[2]);
          const double along = std::max(0.0, beam[0] * gr[0] + beam[1] * gr[1] + beam[2] * gr[2]);
          exact[v] = static_cast<float>(0.05 * hu[v] + 0.3 * mag + (withBeam ? 0.7 * along : 0.0) + 12.0);
        }
    itk::spinereg::IntensityGradientPatchLC2 fit;
    fit.Prepare(n, G, exact, mask, 2, 3);
    fit.SetGradientFeatures(withBeam ? itk::spinereg::IntensityGradientPatchLC2::GradientFeatures::MagnitudeAndBeam
                                     : itk::spinereg::IntensityGradientPatchLC2::GradientFeatures::Magnitude,
                            beam);
    EXPECT_NEAR(fit.Evaluate(hu.data(), four), 1.0, 1e-5);
  }
  // Nothing qualifies: a clear error; the features need the grid first.
  itk::spinereg::IntensityGradientPatchLC2 none;
  EXPECT_THROW(none.SetGradientFeatures(itk::spinereg::IntensityGradientPatchLC2::GradientFeatures::Magnitude, beam),
               itk::ExceptionObject);
  std::vector<unsigned char> empty(nv, 0);
  EXPECT_THROW(none.Prepare(n, G, u, empty, 2, 3), itk::ExceptionObject);
}

TEST(IntensityGradientPatchLC2, EchoFeatureHoldsAThickBoneEchoAtTheSurface)
{
  // A bone surface across the beam (+y), its ultrasound a bright echo 3 voxels
  // thick from the surface down, then shadow; speckle everywhere. Scanned
  // along the beam, the fit without the echo feature prefers the CT moved
  // deeper (2 voxels: its gradient in the middle of the echo); with a 2 mm
  // echo feature (the surface's own central differences cover the echo's
  // first voxel) the truth scores best (3 mm would pull it 1 voxel up).
  const long                      n[3] = { 30, 40, 30 };
  const double                    G[9] = { 1, 0, 0, 0, 1, 0, 0, 0, 1 };
  const double                    beam[3] = { 0.0, 1.0, 0.0 };
  const size_t                    nv = static_cast<size_t>(n[0] * n[1] * n[2]);
  std::mt19937                    rng(11);
  std::normal_distribution<float> g(0.0f, 1.0f);
  auto               surface = [](long i, long k) { return 18.0 + 3.0 * std::sin(0.35 * i) + 2.0 * std::cos(0.3 * k); };
  std::vector<float> u(nv);
  std::vector<unsigned char> mask(nv, 0);
  for (long k = 0; k < n[2]; ++k)
    for (long j = 0; j < n[1]; ++j)
      for (long i = 0; i < n[0]; ++i)
      {
        const size_t v = static_cast<size_t>(i + n[0] * (j + n[1] * k));
        const double depth = j - std::floor(surface(i, k));
        const double echo = depth >= 0 && depth < 3 ? 150.0 : (depth >= 3 ? -30.0 : 0.0);
        u[v] = static_cast<float>(40.0 + echo + 8.0 * g(rng));
        mask[v] = j >= 2 && j + 2 < n[1] ? 1 : 0;
      }
  // The CT with its surface moved `shift` voxels deeper.
  auto ct = [&](long shift) {
    std::vector<float> hu(nv);
    for (long k = 0; k < n[2]; ++k)
      for (long j = 0; j < n[1]; ++j)
        for (long i = 0; i < n[0]; ++i)
        {
          hu[static_cast<size_t>(i + n[0] * (j + n[1] * k))] = j - shift >= std::floor(surface(i, k)) ? 1000.0f : 40.0f;
        }
    return hu;
  };
  auto threader = itk::MultiThreaderBase::New();
  for (const double echoDepth : { 0.0, 2.0 })
  {
    itk::spinereg::IntensityGradientPatchLC2 lc2;
    lc2.Prepare(n, G, u, mask, 3, 3);
    lc2.SetGradientFeatures(
      itk::spinereg::IntensityGradientPatchLC2::GradientFeatures::MagnitudeAndBeam, beam, echoDepth);
    long   best = -99;
    double bestValue = -1.0;
    for (long shift = -3; shift <= 4; ++shift)
    {
      const double value = lc2.Evaluate(ct(shift).data(), threader);
      if (value > bestValue)
      {
        bestValue = value;
        best = shift;
      }
    }
    if (echoDepth > 0.0)
    {
      EXPECT_EQ(best, 0) << "with the echo feature the surface is found where it is";
    }
    else
    {
      EXPECT_GE(best, 1) << "without it the thick echo pulls the CT deeper";
    }
  }
}

TEST(LC2Moments, FieldOfViewTotalsScoreTheVoxelsTheCTDoesNotCover)
{
  // Ten field-of-view voxels: six the CT covers (fit set), four it does not.
  const double              p[6] = { -1400, -1300, -1350, -1200, -1420, -1250 };
  const double              r[6] = { 0.1, 0.5, 0.2, 0.9, 0.0, 0.4 };
  const double              u[10] = { 10, 40, 18, 70, 5, 35, 60, 20, 90, 15 };
  itk::spinereg::LC2Moments m;
  for (int v = 0; v < 6; ++v)
  {
    m.AddFit(p[v], r[v], u[v]);
  }
  const auto covered = itk::spinereg::ComputeLC2FromMoments(m, 0.0);
  double     n = 0, su = 0, suu = 0;
  for (double x : u)
  {
    n += 1;
    su += x;
    suu += x * x;
  }
  m.SetFieldOfViewTotals(n, su, suu);
  EXPECT_DOUBLE_EQ(m.OutsideN, 4.0);
  const auto all = itk::spinereg::ComputeLC2FromMoments(m, 0.0);
  // Reference: residuals of the six fitted voxels plus the four outside ones about their own mean,
  // over the variance of all ten.
  const double outMean = (60 + 20 + 90 + 15) / 4.0;
  double       outSS = 0;
  for (int v = 6; v < 10; ++v)
  {
    outSS += (u[v] - outMean) * (u[v] - outMean);
  }
  const double mean = su / n, var = suu / n - mean * mean;
  EXPECT_NEAR(all.NumberOfVoxels, 10.0, 0.0);
  EXPECT_NEAR(all.LC2, 1.0 - (covered.SumSquaredResiduals + outSS) / (10.0 * var), 1e-9);
  // Leaving voxels out can only flatter the fit: the whole field of view scores lower here.
  EXPECT_LT(all.LC2, covered.LC2);
  // Totals that the accumulated voxels already account for add nothing.
  itk::spinereg::LC2Moments same = m;
  same.SetFieldOfViewTotals(6, 10 + 40 + 18 + 70 + 5 + 35, 100 + 1600 + 324 + 4900 + 25 + 1225);
  EXPECT_DOUBLE_EQ(same.OutsideN, 0.0);
  EXPECT_NEAR(itk::spinereg::ComputeLC2FromMoments(same, 0.0).LC2, covered.LC2, 1e-12);
}

TEST(IntensityGradientPatchLC2, EvaluateChangeGivesEvaluatesValueBitForBit)
{
  // A CT changed inside boxes (one at a time, from the same base): the
  // evaluation of the change must be the whole evaluation's, to the bit, with
  // the echo feature (reaching outside the box along the beam) and any threads.
  const long                      n[3] = { 31, 27, 25 };
  const double                    G[9] = { 1 / 1.5, 0, 0, 0, 1.0, 0, 0, 0, 0.5 };
  const double                    beam[3] = { 0.0, 0.6, 0.8 };
  const auto                      grid = MakeSlabGrid(n, 3, 0.05f);
  const std::vector<float> &      hu = grid.HU;
  std::mt19937                    rng(3);
  std::normal_distribution<float> g(0.0f, 1.0f);
  auto                            one = itk::MultiThreaderBase::New();
  one->SetMaximumNumberOfThreads(1);
  one->SetNumberOfWorkUnits(1);
  auto three = itk::MultiThreaderBase::New();
  three->SetMaximumNumberOfThreads(3);
  three->SetNumberOfWorkUnits(3);
  for (const double echoDepth : { 0.0, 3.5 })
  {
    itk::spinereg::IntensityGradientPatchLC2 lc2;
    lc2.Prepare(n, G, grid.U, grid.Mask, 2, 3);
    lc2.SetGradientFeatures(
      itk::spinereg::IntensityGradientPatchLC2::GradientFeatures::MagnitudeAndBeam, beam, echoDepth);
    const long box0[6] = { 0, 0, 0, 1, 1, 1 };
    EXPECT_THROW(lc2.EvaluateChange(hu.data(), box0, one), itk::ExceptionObject); // no base yet
    const double base = lc2.EvaluateAndKeep(hu.data(), three);
    EXPECT_EQ(base, lc2.Evaluate(hu.data(), one));
    // Boxes inside, at the faces, one voxel, empty, and beyond the grid (clipped).
    const long boxes[][6] = { { 8, 6, 5, 17, 14, 12 },    { 0, 0, 0, 6, 27, 4 },      { 20, 3, 18, 31, 27, 25 },
                              { 15, 13, 12, 16, 14, 13 }, { 10, 10, 10, 10, 20, 20 }, { -5, 20, -3, 40, 40, 9 } };
    for (const auto & box : boxes)
    {
      std::vector<float> changed = hu;
      for (long k = std::max(0L, box[2]); k < std::min(n[2], box[5]); ++k)
        for (long j = std::max(0L, box[1]); j < std::min(n[1], box[4]); ++j)
          for (long i = std::max(0L, box[0]); i < std::min(n[0], box[3]); ++i)
          {
            changed[static_cast<size_t>(i + n[0] * (j + n[1] * k))] += 300.0f * g(rng);
          }
      for (auto * threader : { one.GetPointer(), three.GetPointer() })
      {
        const double whole = lc2.Evaluate(changed.data(), threader);
        // After Evaluate() the working buffers are not the base's: EvaluateChange must not use them.
        EXPECT_EQ(lc2.EvaluateChange(changed.data(), box, threader), whole)
          << "box " << box[0] << "," << box[1] << "," << box[2] << " echo " << echoDepth;
        // Twice in a row (from its own restored buffers).
        EXPECT_EQ(lc2.EvaluateChange(changed.data(), box, threader), whole);
      }
      if (box[0] < box[3] && box[1] < box[4])
      {
        EXPECT_NE(lc2.Evaluate(changed.data(), one), base) << "the change must matter";
      }
    }
    // The base is unchanged by the changes.
    const long none[6] = { 3, 3, 3, 3, 3, 3 };
    EXPECT_EQ(lc2.EvaluateChange(hu.data(), none, one), base);
    EXPECT_EQ(lc2.EvaluateChange(hu.data(), boxes[0], one), base);
    // New features drop the base.
    lc2.SetGradientFeatures(itk::spinereg::IntensityGradientPatchLC2::GradientFeatures::Magnitude, beam, echoDepth);
    EXPECT_THROW(lc2.EvaluateChange(hu.data(), boxes[0], one), itk::ExceptionObject);
  }
}
