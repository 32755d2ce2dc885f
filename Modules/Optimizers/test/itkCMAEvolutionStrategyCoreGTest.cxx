/*=========================================================================
 *
 *  SpineReg: tests of the pure Eigen CMA-ES core.
 *
 *=========================================================================*/
#include "itkCMAEvolutionStrategyCore.h"
#include "spineregCMAESProblems.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

using Core = itk::spinereg::CMAEvolutionStrategyCore;
using Vector = Core::VectorType;
namespace prob = spinereg_cmaes_problems;

namespace
{
Core::Result
Solve(const std::string & name, int n, std::uint64_t seed, std::uint64_t budget, double target = 1e-8)
{
  prob::Problem  p = prob::MakeProblem(name, n);
  Core::Settings s = p.Settings;
  s.Seed = seed;
  s.TargetValue = target;
  s.MaxEvaluations = budget;
  Core core;
  return core.Minimize(p.Batch, p.X0, s);
}
} // namespace

TEST(CMAEvolutionStrategyCore, DefaultStrategyParameters)
{
  EXPECT_EQ(Core::DefaultPopulationSize(6), 9u);
  EXPECT_EQ(Core::DefaultPopulationSize(18), 12u);
  EXPECT_EQ(Core::DefaultPopulationSize(2), 6u);
  Core           core;
  Core::Settings s;
  core.Initialize(Vector::Zero(6), 1.0, 9, s);
  EXPECT_NEAR(core.GetMuEff(), 2.8406104297170534, 1e-12);
  const auto & w = core.GetWeights();
  ASSERT_EQ(w.size(), 9u);
  double pos = 0.0, neg = 0.0;
  for (size_t i = 0; i < w.size(); ++i)
  {
    (w[i] > 0 ? pos : neg) += w[i];
    if (i > 0)
    {
      EXPECT_LE(w[i], w[i - 1]); // decreasing
    }
  }
  EXPECT_NEAR(pos, 1.0, 1e-12);
  EXPECT_EQ(w[4], 0.0); // ln(5) - ln(5)
  // Negative weights: sum = -min(alpha_mu, alpha_mueff, alpha_posdef).
  const double n = 6.0, mueff = core.GetMuEff();
  const double c1 = 2.0 / ((n + 1.3) * (n + 1.3) + mueff);
  const double cmu = std::min(1.0 - c1, 2.0 * (mueff - 2.0 + 1.0 / mueff) / ((n + 2.0) * (n + 2.0) + mueff));
  double       wn2 = 0.0, wn = 0.0;
  for (unsigned i = 5; i < 9; ++i)
  {
    const double v = std::log(5.0) - std::log(i + 1.0);
    wn += v;
    wn2 += v * v;
  }
  const double mueffMinus = wn * wn / wn2;
  const double alpha =
    std::min({ 1.0 + c1 / cmu, 1.0 + 2.0 * mueffMinus / (mueff + 2.0), (1.0 - c1 - cmu) / (n * cmu) });
  EXPECT_NEAR(neg, -alpha, 1e-12);
  EXPECT_EQ(core.GetCovariance(), Eigen::MatrixXd::Identity(6, 6));
}

TEST(CMAEvolutionStrategyCore, BoundReflection)
{
  const Vector l = Vector::Constant(1, 0.0), u = Vector::Constant(1, 1.0);
  auto         T = [&](double x) { return Core::ApplyBounds(Vector::Constant(1, x), l, u)[0]; };
  EXPECT_DOUBLE_EQ(T(0.3), 0.3);
  EXPECT_DOUBLE_EQ(T(1.5), 0.5);
  EXPECT_DOUBLE_EQ(T(-0.25), 0.25);
  EXPECT_DOUBLE_EQ(T(2.25), 0.25);
  EXPECT_DOUBLE_EQ(T(3.5), 0.5);
  EXPECT_DOUBLE_EQ(T(-1.75), 0.25);
  // Continuity across the bound and in the far field.
  EXPECT_NEAR(T(1.0 + 1e-9), 1.0, 1e-8);
  for (double x = -100.0; x < 100.0; x += 0.377)
  {
    const double y = T(x);
    EXPECT_GE(y, 0.0);
    EXPECT_LE(y, 1.0);
  }
  // One-sided bounds mirror.
  const Vector inf = Vector::Constant(1, std::numeric_limits<double>::infinity());
  EXPECT_DOUBLE_EQ(Core::ApplyBounds(Vector::Constant(1, -3.0), l, inf)[0], 3.0);
  EXPECT_DOUBLE_EQ(Core::ApplyBounds(Vector::Constant(1, 4.0), -inf, u)[0], -2.0);
  // No bounds: identity.
  EXPECT_DOUBLE_EQ(Core::ApplyBounds(Vector::Constant(1, 7.0), Vector(), Vector())[0], 7.0);
}

TEST(CMAEvolutionStrategyCore, SphereAndEllipsoidWithinBudget)
{
  // Evaluation counts typical of (mu/mu_w, lambda)-CMA-ES: sphere n=6 ~1000,
  // n=18 ~2700; ellipsoid (cond 1e6) n=6 ~2200, n=18 ~11000. A missing
  // step-size or covariance adaptation needs many times more.
  for (std::uint64_t seed : { 1u, 7u })
  {
    Core::Result r = Solve("sphere", 6, seed, 1600);
    EXPECT_LE(r.BestValue, 1e-8) << "seed " << seed;
    EXPECT_EQ(r.Reason, Core::StopReason::TargetValue);
    r = Solve("sphere", 18, seed, 3600);
    EXPECT_LE(r.BestValue, 1e-8) << "seed " << seed;
    r = Solve("ellipsoid", 6, seed, 3300);
    EXPECT_LE(r.BestValue, 1e-8) << "seed " << seed;
    r = Solve("ellipsoid", 18, seed, 14000);
    EXPECT_LE(r.BestValue, 1e-8) << "seed " << seed;
    EXPECT_LE(r.Evaluations, 14000u);
  }
}

TEST(CMAEvolutionStrategyCore, RosenbrockWithinBudget)
{
  for (std::uint64_t seed : { 1u, 2u })
  {
    Core::Result r = Solve("rosenbrock", 6, seed, 5000);
    EXPECT_LE(r.BestValue, 1e-8) << "seed " << seed;
    EXPECT_NEAR(r.BestPoint[0], 1.0, 1e-3);
    r = Solve("rosenbrock", 18, seed, 22000);
    EXPECT_LE(r.BestValue, 1e-8) << "seed " << seed;
    EXPECT_NEAR(r.BestPoint[17], 1.0, 1e-3);
  }
}

TEST(CMAEvolutionStrategyCore, RastriginNeedsAndUsesIPOPRestarts)
{
  prob::Problem  p = prob::MakeProblem("rastrigin", 6);
  Core::Settings s = p.Settings;
  s.Seed = 2;
  s.TargetValue = 1e-8;
  s.MaxEvaluations = 400000;
  std::vector<unsigned int> lambdas;
  Core                      core;
  Core::Result              r = core.Minimize(p.Batch, p.X0, s, [&](const Core::IterationInfo & info) {
    if (lambdas.size() <= info.Run)
    {
      lambdas.push_back(info.PopulationSize);
    }
    return true;
  });
  EXPECT_LE(r.BestValue, 1e-8);
  EXPECT_GT(r.Runs, 1u); // the default population does not solve Rastrigin from x0 = 3 for this seed
  ASSERT_EQ(lambdas.size(), r.Runs);
  for (size_t i = 0; i < lambdas.size(); ++i)
  {
    EXPECT_EQ(lambdas[i], 9u << i); // population doubling
  }
  for (Eigen::Index i = 0; i < r.BestPoint.size(); ++i)
  {
    EXPECT_NEAR(r.BestPoint[i], 0.0, 1e-4);
  }
  // Without restarts the same seed ends in a local minimum.
  s.NumberOfRestarts = 0;
  Core         single;
  Core::Result r1 = single.Minimize(p.Batch, p.X0, s);
  EXPECT_GT(r1.BestValue, 0.5);
}

TEST(CMAEvolutionStrategyCore, Rastrigin18WithRestarts)
{
  const Core::Result r = Solve("rastrigin", 18, 1, 1500000);
  EXPECT_LE(r.BestValue, 1e-8);
  EXPECT_GT(r.Runs, 2u);
}

TEST(CMAEvolutionStrategyCore, StepSizeGrowsOnLinearAndShrinksOnSphere)
{
  Core::Settings s;
  s.Sigma0 = 1.0;
  s.Seed = 3;
  double lastSigma = 0.0;
  Core   core;
  auto   linear = [](const std::vector<Vector> & pts, std::vector<double> & v) {
    for (size_t k = 0; k < pts.size(); ++k)
    {
      v[k] = pts[k][0];
    }
  };
  s.MaxIterationsPerRun = 40;
  s.EnableStagnation = false;
  s.TolUpSigma = 1e300;
  core.Minimize(linear, Vector::Zero(6), s, [&](const Core::IterationInfo & i) {
    lastSigma = i.Sigma;
    return true;
  });
  EXPECT_GT(lastSigma, 20.0); // cumulative step-size adaptation: exponential growth
  s.MaxIterationsPerRun = 200;
  s.Sigma0 = 100.0;
  prob::Problem sphere = prob::MakeProblem("sphere", 6);
  Core          core2;
  core2.Minimize(sphere.Batch, Vector::Zero(6), s, [&](const Core::IterationInfo & i) {
    lastSigma = i.Sigma;
    return true;
  });
  EXPECT_LT(lastSigma, 1e-3);
}

TEST(CMAEvolutionStrategyCore, CovarianceLearnsInverseHessianOfEllipsoid)
{
  prob::Problem  p = prob::MakeProblem("ellipsoid", 6);
  Core::Settings s = p.Settings;
  s.Seed = 4;
  s.TargetValue = 1e-12;
  Core core;
  core.Minimize(p.Batch, p.X0, s);
  const Eigen::MatrixXd & C = core.GetCovariance();
  // Hessian diag(1e6^{i/5}): C should be close to proportional to its inverse.
  const double cond = C(0, 0) / C(5, 5);
  EXPECT_GT(cond, 1e5);
  EXPECT_LT(cond, 1e7);
  for (int i = 0; i + 1 < 6; ++i)
  {
    const double ratio = C(i, i) / C(i + 1, i + 1); // expected 1e6^{1/5} ~ 15.8
    EXPECT_GT(ratio, 5.0);
    EXPECT_LT(ratio, 50.0);
  }
}

TEST(CMAEvolutionStrategyCore, DeterministicForASeed)
{
  const Core::Result a = Solve("rosenbrock", 6, 11, 3000, -1.0);
  const Core::Result b = Solve("rosenbrock", 6, 11, 3000, -1.0);
  const Core::Result c = Solve("rosenbrock", 6, 12, 3000, -1.0);
  EXPECT_EQ(a.Evaluations, b.Evaluations);
  EXPECT_EQ(a.BestValue, b.BestValue);
  EXPECT_TRUE((a.BestPoint.array() == b.BestPoint.array()).all());
  EXPECT_NE(a.BestValue, c.BestValue);
}

TEST(CMAEvolutionStrategyCore, BoundsAreNeverLeftAndActiveBoundIsFound)
{
  // Minimum at (3,...,3) outside the box [-1, 1]^4: the answer is the corner (1,...,1).
  Core::Settings s;
  s.Sigma0 = 0.5;
  s.Seed = 5;
  s.LowerBounds = Vector::Constant(4, -1.0);
  s.UpperBounds = Vector::Constant(4, 1.0);
  s.MaxEvaluations = 6000;
  bool outside = false;
  auto f = [&](const std::vector<Vector> & pts, std::vector<double> & v) {
    for (size_t k = 0; k < pts.size(); ++k)
    {
      outside = outside || (pts[k].array().abs() > 1.0).any();
      v[k] = (pts[k] - Vector::Constant(4, 3.0)).squaredNorm();
    }
  };
  for (auto method : { Core::BoundHandlingType::Resample, Core::BoundHandlingType::Reflect })
  {
    s.BoundHandling = method;
    outside = false;
    Core               core;
    const Core::Result r = core.Minimize(f, Vector::Zero(4), s);
    EXPECT_FALSE(outside);
    // Reflection converges onto the active bound; truncated sampling
    // (resampling) approaches it but stalls there (its known limitation).
    const double tol = method == Core::BoundHandlingType::Reflect ? 1e-5 : 1e-2;
    for (int i = 0; i < 4; ++i)
    {
      EXPECT_NEAR(r.BestPoint[i], 1.0, tol);
    }
    EXPECT_NEAR(r.BestValue, 16.0, 10 * tol);
    if (method == Core::BoundHandlingType::Resample)
    {
      // The mean is a convex combination of feasible points.
      EXPECT_TRUE((core.GetMean().array().abs() <= 1.0).all());
    }
  }
}

TEST(CMAEvolutionStrategyCore, StoppingCriteria)
{
  prob::Problem p = prob::MakeProblem("sphere", 6);
  // Budget: never more evaluations than allowed, stops with MaxEvaluations.
  Core::Settings s = p.Settings;
  s.MaxEvaluations = 100;
  Core         core;
  Core::Result r = core.Minimize(p.Batch, p.X0, s);
  EXPECT_EQ(r.Reason, Core::StopReason::MaxEvaluations);
  EXPECT_LE(r.Evaluations, 100u);
  EXPECT_GT(r.Evaluations, 90u);
  // Free run: converges and stops by a local test (TolFun / TolX).
  s.MaxEvaluations = 0;
  r = core.Minimize(p.Batch, p.X0, s);
  EXPECT_TRUE(r.Reason == Core::StopReason::TolFun || r.Reason == Core::StopReason::TolX) << r.Description;
  EXPECT_LT(r.BestValue, 1e-12);
  // Callback stop.
  unsigned calls = 0;
  r = core.Minimize(p.Batch, p.X0, s, [&](const Core::IterationInfo &) { return ++calls < 5; });
  EXPECT_EQ(r.Reason, Core::StopReason::UserRequest);
  EXPECT_EQ(r.Generations, 5u);
  // Generations per run.
  s.MaxIterationsPerRun = 7;
  r = core.Minimize(p.Batch, p.X0, s);
  EXPECT_EQ(r.Reason, Core::StopReason::MaxIterations);
  EXPECT_EQ(r.Generations, 7u);
  // A flat function stops (TolFun) instead of running forever.
  Core::Settings flat;
  flat.MaxEvaluations = 100000;
  auto constant = [](const std::vector<Vector> & pts, std::vector<double> & v) { v.assign(pts.size(), 1.0); };
  r = core.Minimize(constant, Vector::Zero(3), flat);
  EXPECT_NE(r.Reason, Core::StopReason::MaxEvaluations) << r.Description;
}

TEST(CMAEvolutionStrategyCore, NaNValuesAreWorst)
{
  // f is NaN for x_0 < 0; the minimum at (1,1,1) is still found.
  auto f = [](const std::vector<Vector> & pts, std::vector<double> & v) {
    for (size_t k = 0; k < pts.size(); ++k)
    {
      v[k] = pts[k][0] < 0 ? std::numeric_limits<double>::quiet_NaN() : (pts[k] - Vector::Ones(3)).squaredNorm();
    }
  };
  Core::Settings s;
  s.Sigma0 = 1.0;
  s.Seed = 9;
  s.TargetValue = 1e-10;
  s.MaxEvaluations = 5000;
  Core               core;
  const Core::Result r = core.Minimize(f, Vector::Constant(3, 0.5), s);
  EXPECT_LE(r.BestValue, 1e-10);
}

TEST(CMAEvolutionStrategyCore, BadSettingsThrow)
{
  Core           core;
  Core::Settings s;
  auto           f = [](const std::vector<Vector> & pts, std::vector<double> & v) { v.assign(pts.size(), 0.0); };
  EXPECT_THROW(core.Minimize(f, Vector(), s), std::invalid_argument);
  Vector nanx = Vector::Zero(2);
  nanx[1] = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(core.Minimize(f, nanx, s), std::invalid_argument);
  s.Sigma0 = 0.0;
  EXPECT_THROW(core.Minimize(f, Vector::Zero(2), s), std::invalid_argument);
  s.Sigma0 = 1.0;
  s.PopulationSize = 1;
  EXPECT_THROW(core.Minimize(f, Vector::Zero(2), s), std::invalid_argument);
  s.PopulationSize = 0;
  s.LowerBounds = Vector::Constant(3, -1.0);
  s.UpperBounds = Vector::Constant(3, 1.0);
  EXPECT_THROW(core.Minimize(f, Vector::Zero(2), s), std::invalid_argument); // wrong size
  s.LowerBounds = Vector::Constant(2, 1.0);
  s.UpperBounds = Vector::Constant(2, 1.0);
  EXPECT_THROW(core.Minimize(f, Vector::Zero(2), s), std::invalid_argument); // empty interval
  s.LowerBounds = Vector::Constant(2, 1.0);
  s.UpperBounds = Vector::Constant(2, 2.0);
  EXPECT_THROW(core.Minimize(f, Vector::Zero(2), s), std::invalid_argument); // x0 outside
  s.LowerBounds = Vector();
  s.UpperBounds = Vector();
  EXPECT_THROW(core.Minimize(Core::BatchFunctionType(), Vector::Zero(2), s), std::invalid_argument);
  auto wrongCount = [](const std::vector<Vector> &, std::vector<double> & v) { v.assign(1, 0.0); };
  EXPECT_THROW(core.Minimize(wrongCount, Vector::Zero(2), s), std::runtime_error);
}
