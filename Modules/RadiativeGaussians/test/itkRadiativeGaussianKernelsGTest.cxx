/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkRadiativeGaussianKernels.h"
#include "itkRadiativeGaussianSet.h"
#include "itkSpineRegRigidPose.h"

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <random>
#include <sstream>

using namespace itk::radgs;

namespace
{
// Checks the gradient with respect to rho, p and M (gRho, gP, gM) of a
// function f of one Gaussian's 11 parameters (rho, p, q, log s), chained to q
// and log s, against central differences of f at par (relative tolerance).
template <typename F>
void
ExpectParameterGradientMatches(F            f,
                               const double par[11],
                               double       gRho,
                               const Vec3 & gP,
                               const Mat3 & gM,
                               double       tolerance)
{
  const Vec4 q(par[4], par[5], par[6], par[7]);
  const Vec3 ls(par[8], par[9], par[10]);
  Vec4       gq = Vec4::Zero();
  Vec3       gs = Vec3::Zero();
  ChainInverseCovarianceGradient(q, ls, gM, gq, gs);
  const double analytic[11] = { gRho, gP[0], gP[1], gP[2], gq[0], gq[1], gq[2], gq[3], gs[0], gs[1], gs[2] };
  for (int k = 0; k < 11; ++k)
  {
    double       xp[11], xm[11];
    const double h = 1e-6;
    std::copy(par, par + 11, xp);
    std::copy(par, par + 11, xm);
    xp[k] += h;
    xm[k] -= h;
    const double fd = (f(xp) - f(xm)) / (2 * h);
    EXPECT_NEAR(analytic[k], fd, tolerance * (1 + std::abs(fd))) << "parameter " << k;
  }
}

// Brute-force line integral by composite Simpson on [-L, L] around the closest point.
double
NumericLineIntegral(double rho, const Vec3 & p, const Mat3 & M, const Vec3 & s, const Vec3 & omega)
{
  const double l0 = omega.dot(p - s);
  const double L = 200.0;
  const int    n = 20000;
  const double h = 2 * L / n;
  double       sum = 0.0;
  for (int k = 0; k <= n; ++k)
  {
    const Vec3   x = s + (l0 - L + k * h) * omega;
    const Vec3   d = x - p;
    const double f = rho * std::exp(-0.5 * d.dot(M * d));
    sum += f * ((k == 0 || k == n) ? 1 : (k % 2 ? 4 : 2));
  }
  return sum * h / 3.0;
}

Vec4
SomeQuaternion()
{
  return Vec4(0.8, -0.3, 0.45, 0.25); // not unit on purpose
}
} // namespace

TEST(RadiativeGaussianKernels, QuaternionRotationIsProperAndMatchesEigen)
{
  const Vec4               q = SomeQuaternion();
  const Mat3               R = QuaternionToRotation(q);
  const Eigen::Quaterniond e(q[0], q[1], q[2], q[3]);
  EXPECT_LT((R - e.normalized().toRotationMatrix()).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_LT((R.transpose() * R - Mat3::Identity()).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_NEAR(R.determinant(), 1.0, 1e-12);
}

TEST(RadiativeGaussianKernels, QuaternionDerivativesMatchFiniteDifferences)
{
  const Vec4 q = SomeQuaternion();
  Mat3       dR[4];
  QuaternionRotationDerivatives(q, dR);
  const double h = 1e-6;
  for (int j = 0; j < 4; ++j)
  {
    Vec4 qp = q, qm = q;
    qp[j] += h;
    qm[j] -= h;
    const Mat3 fd = (QuaternionToRotation(qp) - QuaternionToRotation(qm)) / (2 * h);
    EXPECT_LT((fd - dR[j]).cwiseAbs().maxCoeff(), 1e-7) << "component " << j;
  }
}

TEST(RadiativeGaussianKernels, EulerRotationMatchesITKAndItsDerivatives)
{
  const Vec3 angles(0.3, -0.7, 1.1);
  Mat3       dR[3];
  const Mat3 R = EulerZXYRotation(angles, dR);
  auto       t = itk::spinereg::RigidTransformType::New();
  t->SetRotation(angles[0], angles[1], angles[2]);
  for (int r = 0; r < 3; ++r)
  {
    for (int c = 0; c < 3; ++c)
    {
      EXPECT_NEAR(R(r, c), t->GetMatrix()[r][c], 1e-12);
    }
  }
  const double h = 1e-6;
  for (int k = 0; k < 3; ++k)
  {
    Vec3 ap = angles, am = angles;
    ap[k] += h;
    am[k] -= h;
    const Mat3 fd = (EulerZXYRotation(ap) - EulerZXYRotation(am)) / (2 * h);
    EXPECT_LT((fd - dR[k]).cwiseAbs().maxCoeff(), 1e-8) << "angle " << k;
  }
}

TEST(RadiativeGaussianKernels, IsotropicLineIntegralIsClosedForm)
{
  // sigma = 3 mm, ray 4 mm from the centre: rho sigma sqrt(2 pi) exp(-r^2 / (2 sigma^2)).
  const double      sigma = 3.0, rho = 0.7, r = 4.0;
  const Vec3        p(10, -5, 2);
  const Mat3        M = Mat3::Identity() / (sigma * sigma);
  const Vec3        omega = Vec3(1, 2, -0.5).normalized();
  const Vec3        perp = omega.cross(Vec3(0, 0, 1)).normalized();
  const Vec3        s = p + r * perp - 500.0 * omega;
  LineIntegralTerms terms;
  ASSERT_TRUE(GaussianLineIntegral(rho, p, M, s, omega, 1e9, terms));
  EXPECT_NEAR(terms.Value, rho * sigma * std::sqrt(2 * M_PI) * std::exp(-r * r / (2 * sigma * sigma)), 1e-12);
  // Beyond the cut-off (E = r^2 / sigma^2 = 1.78 > 1): zero and false.
  EXPECT_FALSE(GaussianLineIntegral(rho, p, M, s, omega, 1.0, terms));
  EXPECT_EQ(terms.Value, 0.0);
}

TEST(RadiativeGaussianKernels, AnisotropicObliqueLineIntegralMatchesQuadrature)
{
  const Vec3 logScale(std::log(2.0), std::log(5.0), std::log(0.8));
  const Mat3 M = InverseCovariance(QuaternionToRotation(SomeQuaternion()), logScale);
  const Vec3 p(1, 2, 3);
  for (const Vec3 & off : { Vec3(0.5, -1.0, 0.3), Vec3(2.0, 1.0, -1.5), Vec3(-3, 0, 0.5) })
  {
    const Vec3        omega = Vec3(0.3, -0.8, 0.52).normalized();
    const Vec3        s = p + off - 300.0 * omega;
    LineIntegralTerms terms;
    ASSERT_TRUE(GaussianLineIntegral(1.3, p, M, s, omega, 1e9, terms));
    EXPECT_NEAR(terms.Value, NumericLineIntegral(1.3, p, M, s, omega), 1e-9 * (1 + terms.Value));
  }
}

TEST(RadiativeGaussianKernels, LineIntegralGradientsMatchFiniteDifferences)
{
  // Full chain: parameters (rho, p, q, s) -> integral.
  const Vec3 s0(-400, 30, 20);
  const Vec3 omega = (Vec3(5, -2, 1) - s0).normalized();
  double     par[11] = { 0.9, 4, -1, 2.5, 0.8, -0.3, 0.45, 0.25, std::log(3.0), std::log(1.5), std::log(4.0) };
  auto       f = [&](const double * x) {
    const Vec4        q(x[4], x[5], x[6], x[7]);
    const Mat3        M = InverseCovariance(QuaternionToRotation(q), Vec3(x[8], x[9], x[10]));
    LineIntegralTerms t;
    GaussianLineIntegral(x[0], Vec3(x[1], x[2], x[3]), M, s0, omega, 1e9, t);
    return t.Value;
  };
  const Vec4        q(par[4], par[5], par[6], par[7]);
  const Vec3        ls(par[8], par[9], par[10]);
  const Mat3        M = InverseCovariance(QuaternionToRotation(q), ls);
  LineIntegralTerms t;
  ASSERT_TRUE(GaussianLineIntegral(par[0], Vec3(par[1], par[2], par[3]), M, s0, omega, 1e9, t));
  double gRho = 0;
  Vec3   gP = Vec3::Zero();
  Mat3   gM = Mat3::Zero();
  AccumulateLineIntegralGradient(t, M, omega, 1.0, gRho, gP, gM);
  ExpectParameterGradientMatches(f, par, gRho, gP, gM, 1e-6);
}

TEST(RadiativeGaussianKernels, DensityGradientsMatchFiniteDifferences)
{
  const Vec3 x(2, 1, -1);
  double     par[11] = { 0.6, 1, 0.5, 0.2, 0.9, 0.1, -0.4, 0.2, std::log(2.0), std::log(1.2), std::log(0.9) };
  auto       f = [&](const double * v) {
    const Mat3 M = InverseCovariance(QuaternionToRotation(Vec4(v[4], v[5], v[6], v[7])), Vec3(v[8], v[9], v[10]));
    return GaussianDensity(v[0], M, x - Vec3(v[1], v[2], v[3]), 1e9);
  };
  const Vec4 q(par[4], par[5], par[6], par[7]);
  const Vec3 ls(par[8], par[9], par[10]);
  const Mat3 M = InverseCovariance(QuaternionToRotation(q), ls);
  double     gRho = 0;
  Vec3       gP = Vec3::Zero();
  Mat3       gM = Mat3::Zero();
  AccumulateDensityGradient(par[0], M, x - Vec3(par[1], par[2], par[3]), 1e9, 1.0, gRho, gP, gM);
  ExpectParameterGradientMatches(f, par, gRho, gP, gM, 1e-7);
}

// ---------------------------------------------------------------- the set

namespace
{
itk::RadiativeGaussianSet
TwoGaussians()
{
  itk::RadiativeGaussianSet           set;
  itk::RadiativeGaussianSet::Gaussian g;
  g.Density = 0.02;
  g.Center = { { 1.5, -2.0, 30.0 } };
  g.Quaternion = { { 0.9, 0.1, -0.2, 0.3 } };
  g.LogScale = { { std::log(2.0), std::log(3.0), std::log(1.0) } };
  set.AddGaussian(g);
  g.Density = 0.035;
  g.Center = { { -4.0, 6.0, 25.0 } };
  g.Quaternion = { { 1, 0, 0, 0 } };
  g.LogScale = { { 0.1, 0.2, -0.3 } };
  set.AddGaussian(g);
  return set;
}
} // namespace

TEST(RadiativeGaussianSet, TextRoundTripIsExact)
{
  const auto        set = TwoGaussians();
  const std::string file = (std::filesystem::temp_directory_path() / "radgs_roundtrip_test.radgs").string();
  set.Write(file);
  const auto back = itk::RadiativeGaussianSet::Read(file);
  std::remove(file.c_str());
  ASSERT_EQ(back.GetNumberOfGaussians(), 2u);
  for (size_t k = 0; k < set.GetParameters().size(); ++k)
  {
    EXPECT_EQ(back.GetParameters()[k], set.GetParameters()[k]) << k;
  }
}

TEST(RadiativeGaussianSet, ValidationRejectsBadGaussians)
{
  auto set = TwoGaussians();
  EXPECT_NO_THROW(set.Validate());
  auto bad = set;
  bad.GetParameters()[3] = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(bad.Validate(), itk::ExceptionObject);
  bad = set;
  bad.GetParameters()[0] = -1.0;
  EXPECT_THROW(bad.Validate(), itk::ExceptionObject);
  bad = set;
  for (int k = 4; k < 8; ++k)
  {
    bad.GetParameters()[k] = 0.0;
  }
  EXPECT_THROW(bad.Validate(), itk::ExceptionObject);
  bad = set;
  bad.GetParameters()[9] = std::log(1e-5); // degenerate covariance: a flat Gaussian
  EXPECT_THROW(bad.Validate(), itk::ExceptionObject);
  bad = set;
  bad.GetParameters()[8] = std::log(50.0);
  bad.GetParameters()[10] = std::log(2e-3); // anisotropy 25000
  EXPECT_THROW(bad.Validate(), itk::ExceptionObject);
  EXPECT_THROW(bad.SetParameters(std::vector<double>(12, 1.0)), itk::ExceptionObject);
}

TEST(RadiativeGaussianSet, ReaderRejectsMalformedFiles)
{
  auto parse = [](const std::string & text) {
    std::istringstream is(text);
    return itk::RadiativeGaussianSet::FromStream(is, "test");
  };
  EXPECT_THROW(parse(""), itk::ExceptionObject);
  EXPECT_THROW(parse("something else\ncount 0\n"), itk::ExceptionObject);
  EXPECT_THROW(parse("spinereg-radgs 1\ncount 2\n1 0 0 0 1 0 0 0 0 0 0\n"), itk::ExceptionObject);
  EXPECT_THROW(parse("spinereg-radgs 1\ncount 1\n1 0 0 0 1 0 0 0 0 0\n"), itk::ExceptionObject);
  EXPECT_THROW(parse("spinereg-radgs 1\ncount 1\n1 0 0 0 1 0 0 0 0 0 x\n"), itk::ExceptionObject);
  EXPECT_THROW(parse("spinereg-radgs 1\ncount 1\n1 0 0 0 1 0 0 0 0 0 0\n1 0 0 0 1 0 0 0 0 0 0\n"),
               itk::ExceptionObject);
  EXPECT_THROW(parse("spinereg-radgs 1\ncount 1\n1 0 0 0 0 0 0 0 0 0 0\n"), itk::ExceptionObject); // zero quaternion
  const auto ok = parse("spinereg-radgs 1\n# comment\ncount 1\n# d c q s\n1 0 0 0 1 0 0 0 0 0 0\n");
  EXPECT_EQ(ok.GetNumberOfGaussians(), 1u);
  EXPECT_THROW(itk::RadiativeGaussianSet::Read("/nonexistent/dir/x.radgs"), itk::ExceptionObject);
}

TEST(RadiativeGaussianSet, RigidMotionMovesTheDensity)
{
  const auto                                        set = TwoGaussians();
  itk::spinereg::RigidTransformType::InputPointType c;
  c[0] = 1;
  c[1] = 2;
  c[2] = 28;
  const auto                       T = itk::spinereg::MakeRigidTransform(c, 0.2, -0.3, 0.5, 3, -4, 5);
  const auto                       moved = set.Transformed(T);
  std::mt19937                     rng(3);
  std::uniform_real_distribution<> u(-4, 4);
  for (int k = 0; k < 20; ++k)
  {
    itk::spinereg::RigidTransformType::InputPointType x;
    x[0] = u(rng);
    x[1] = u(rng);
    x[2] = 27 + u(rng);
    const auto y = T->TransformPoint(x);
    EXPECT_NEAR(moved.Evaluate({ { y[0], y[1], y[2] } }), set.Evaluate({ { x[0], x[1], x[2] } }), 1e-12);
  }
  const auto                                        c0 = set.ComputeCentroid();
  itk::spinereg::RigidTransformType::InputPointType cp;
  cp[0] = c0[0];
  cp[1] = c0[1];
  cp[2] = c0[2];
  const auto c1 = moved.ComputeCentroid();
  const auto tc = T->TransformPoint(cp);
  for (int d = 0; d < 3; ++d)
  {
    EXPECT_NEAR(c1[d], tc[d], 1e-9);
  }
}

// ---------------------------------------------------------------- image losses

#include "itkRadiativeGaussianImageLosses.h"

namespace
{
std::vector<float>
RandomImage(size_t n, unsigned seed, double offset)
{
  std::mt19937                     rng(seed);
  std::uniform_real_distribution<> u(0, 1);
  std::vector<float>               v(n);
  for (auto & x : v)
  {
    x = static_cast<float>(offset + u(rng));
  }
  return v;
}

// Central differences of f at x (float buffer), component k.
template <typename F>
double
FiniteDifference(F f, std::vector<float> x, size_t k, float h)
{
  const float x0 = x[k];
  x[k] = x0 + h;
  const double fp = f(x);
  x[k] = x0 - h;
  const double fm = f(x);
  return (fp - fm) / (2.0 * h);
}
} // namespace

TEST(RadiativeGaussianImageLosses, SSIMOfAnImageWithItselfIsOneAndGradientMatches)
{
  const Dims d2 = { { 17, 13, 1 } };
  auto       x = RandomImage(17 * 13, 1, 0.0), y = RandomImage(17 * 13, 2, 0.2);
  EXPECT_NEAR(itk::radgs::SSIM(y.data(), y.data(), d2, 3, 1.0, nullptr), 1.0, 1e-12);
  std::vector<double> g;
  const double        s = itk::radgs::SSIM(x.data(), y.data(), d2, 3, 1.0, &g);
  EXPECT_LT(s, 0.5);
  for (size_t k : { size_t(0), size_t(20), size_t(100), size_t(17 * 13 - 1) })
  {
    const double fd = FiniteDifference(
      [&](const std::vector<float> & v) { return itk::radgs::SSIM(v.data(), y.data(), d2, 3, 1.0, nullptr); },
      x,
      k,
      1e-2f);
    EXPECT_NEAR(g[k], fd, 1e-4 + 1e-3 * std::abs(fd)) << k;
  }
  // 3D.
  const Dims d3 = { { 9, 8, 7 } };
  auto       a = RandomImage(9 * 8 * 7, 3, 0.0), b = RandomImage(9 * 8 * 7, 4, 0.0);
  itk::radgs::SSIM(a.data(), b.data(), d3, 2, 1.0, &g);
  for (size_t k : { size_t(0), size_t(250), size_t(503) })
  {
    const double fd = FiniteDifference(
      [&](const std::vector<float> & v) { return itk::radgs::SSIM(v.data(), b.data(), d3, 2, 1.0, nullptr); },
      a,
      k,
      1e-2f);
    EXPECT_NEAR(g[k], fd, 1e-4 + 1e-3 * std::abs(fd)) << k;
  }
  EXPECT_THROW(itk::radgs::SSIM(a.data(), b.data(), { { 3, 3, 3 } }, 2, 1.0, nullptr), std::invalid_argument);
}

TEST(RadiativeGaussianImageLosses, NCCAndTVGradientsMatchFiniteDifferences)
{
  auto                       x = RandomImage(60, 5, 0.0), y = RandomImage(60, 6, 0.0);
  std::vector<unsigned char> mask(60, 1);
  mask[3] = mask[17] = 0;
  std::vector<double> g;
  const double        ncc = itk::radgs::NormalizedCrossCorrelation(x.data(), y.data(), mask.data(), 60, &g);
  EXPECT_LE(std::abs(ncc), 1.0);
  // NCC of an affine copy is 1.
  std::vector<float> z(60);
  for (size_t k = 0; k < 60; ++k)
  {
    z[k] = 3.0f * y[k] + 2.0f;
  }
  EXPECT_NEAR(itk::radgs::NormalizedCrossCorrelation(z.data(), y.data(), nullptr, 60, nullptr), 1.0, 1e-6);
  for (size_t k : { size_t(0), size_t(3), size_t(31) })
  {
    const double fd = FiniteDifference(
      [&](const std::vector<float> & v) {
        return itk::radgs::NormalizedCrossCorrelation(v.data(), y.data(), mask.data(), 60, nullptr);
      },
      x,
      k,
      1e-2f);
    EXPECT_NEAR(g[k], fd, 1e-5) << k;
  }
  const Dims                  d = { { 5, 4, 3 } };
  const std::array<double, 3> sp = { { 1.0, 2.0, 0.5 } };
  itk::radgs::TotalVariation(x.data(), d, sp, 1e-2, &g);
  for (size_t k : { size_t(0), size_t(7), size_t(59) })
  {
    const double fd = FiniteDifference(
      [&](const std::vector<float> & v) { return itk::radgs::TotalVariation(v.data(), d, sp, 1e-2, nullptr); },
      x,
      k,
      1e-3f);
    EXPECT_NEAR(g[k], fd, 1e-4) << k;
  }
  // A constant image has TV = eps.
  std::vector<float> c(60, 0.3f);
  EXPECT_NEAR(itk::radgs::TotalVariation(c.data(), d, sp, 1e-2, nullptr), 1e-2, 1e-9);
  // L1
  const double l1 = itk::radgs::MeanAbsoluteError(z.data(), y.data(), nullptr, 60, &g);
  EXPECT_GT(l1, 2.0);
  EXPECT_NEAR(g[0], 1.0 / 60, 1e-12);
  EXPECT_TRUE(std::isinf(itk::radgs::PSNR(y.data(), y.data(), 60, 1.0)));
}
