/*=========================================================================
 *
 *  SpineReg: the CMA-ES test problems shared by the unit tests and the
 *  comparison program (Testing/CMAES); compare_cmaes.py defines the same
 *  ones for python3-cmaes.
 *
 *  sphere     f = sum x_i^2,                   x0 = 3,   sigma0 = 2
 *  ellipsoid  f = sum 1e6^((i)/(n-1)) x_i^2,   x0 = 3,   sigma0 = 2   (condition 1e6)
 *  rosenbrock f = sum 100 (x_i^2 - x_{i+1})^2 + (x_i - 1)^2, x0 = 0, sigma0 = 0.5
 *  rastrigin  f = 10 n + sum x_i^2 - 10 cos(2 pi x_i), x0 = 3, sigma0 = 2,
 *             bounds [-5.12, 5.12], IPOP restarts (9), population x2.
 *
 *=========================================================================*/
#ifndef spineregCMAESProblems_h
#define spineregCMAESProblems_h

#include "itkCMAEvolutionStrategyCore.h"

#include <cmath>
#include <stdexcept>
#include <string>

namespace spinereg_cmaes_problems
{
using Core = itk::spinereg::CMAEvolutionStrategyCore;
using Vector = Core::VectorType;

inline double
Sphere(const Vector & x)
{
  return x.squaredNorm();
}
inline double
Ellipsoid(const Vector & x)
{
  const Eigen::Index n = x.size();
  double             f = 0.0;
  for (Eigen::Index i = 0; i < n; ++i)
  {
    const double e = n > 1 ? 6.0 * static_cast<double>(i) / static_cast<double>(n - 1) : 0.0;
    f += std::pow(10.0, e) * x[i] * x[i];
  }
  return f;
}
inline double
Rosenbrock(const Vector & x)
{
  double f = 0.0;
  for (Eigen::Index i = 0; i + 1 < x.size(); ++i)
  {
    const double a = x[i] * x[i] - x[i + 1];
    const double b = x[i] - 1.0;
    f += 100.0 * a * a + b * b;
  }
  return f;
}
inline double
Rastrigin(const Vector & x)
{
  const double pi = 3.14159265358979323846;
  double       f = 10.0 * static_cast<double>(x.size());
  for (Eigen::Index i = 0; i < x.size(); ++i)
  {
    f += x[i] * x[i] - 10.0 * std::cos(2.0 * pi * x[i]);
  }
  return f;
}

struct Problem
{
  double (*Function)(const Vector &);
  Vector                  X0;
  Core::Settings          Settings;
  Core::BatchFunctionType Batch;
};

inline Problem
MakeProblem(const std::string & name, int n)
{
  if (n < 2)
  {
    throw std::invalid_argument("n must be >= 2");
  }
  Problem p;
  p.X0 = Vector::Constant(n, 3.0);
  p.Settings.Sigma0 = 2.0;
  if (name == "sphere")
  {
    p.Function = &Sphere;
  }
  else if (name == "ellipsoid")
  {
    p.Function = &Ellipsoid;
  }
  else if (name == "rosenbrock")
  {
    p.Function = &Rosenbrock;
    p.X0 = Vector::Zero(n);
    p.Settings.Sigma0 = 0.5;
  }
  else if (name == "rastrigin")
  {
    p.Function = &Rastrigin;
    p.Settings.LowerBounds = Vector::Constant(n, -5.12);
    p.Settings.UpperBounds = Vector::Constant(n, 5.12);
    p.Settings.NumberOfRestarts = 9;
  }
  else
  {
    throw std::invalid_argument("unknown problem " + name);
  }
  auto f = p.Function;
  p.Batch = [f](const std::vector<Vector> & pts, std::vector<double> & v) {
    v.resize(pts.size());
    for (size_t k = 0; k < pts.size(); ++k)
    {
      v[k] = f(pts[k]);
    }
  };
  return p;
}
} // namespace spinereg_cmaes_problems

#endif
