/*=========================================================================
 *
 *  SpineReg: spine CT registration to X-ray and ultrasound, as ITK classes.
 *
 *=========================================================================*/
#include "itkCMAEvolutionStrategyCore.h"

#include <Eigen/Eigenvalues>

#include <algorithm>
#include <cmath>
#include <numeric>
#include <sstream>
#include <stdexcept>

namespace itk
{
namespace spinereg
{
namespace
{
constexpr double kPi = 3.14159265358979323846;

double
MedianOf(std::vector<double> v)
{
  if (v.empty())
  {
    return std::numeric_limits<double>::quiet_NaN();
  }
  const size_t h = v.size() / 2;
  std::nth_element(v.begin(), v.begin() + h, v.end());
  double m = v[h];
  if (v.size() % 2 == 0)
  {
    m = 0.5 * (m + *std::max_element(v.begin(), v.begin() + h));
  }
  return m;
}

double
Sanitize(double v)
{
  return std::isnan(v) ? std::numeric_limits<double>::infinity() : v;
}
} // namespace

std::string
CMAEvolutionStrategyCore::StopReasonToString(StopReason reason)
{
  switch (reason)
  {
    case StopReason::None:
      return "None";
    case StopReason::MaxEvaluations:
      return "MaxEvaluations";
    case StopReason::MaxIterations:
      return "MaxIterations";
    case StopReason::TargetValue:
      return "TargetValue";
    case StopReason::TolFun:
      return "TolFun";
    case StopReason::TolX:
      return "TolX";
    case StopReason::TolUpSigma:
      return "TolUpSigma";
    case StopReason::Stagnation:
      return "Stagnation";
    case StopReason::ConditionCov:
      return "ConditionCov";
    case StopReason::NoEffectCoord:
      return "NoEffectCoord";
    case StopReason::NoEffectAxis:
      return "NoEffectAxis";
    case StopReason::UserRequest:
      return "UserRequest";
  }
  return "Unknown";
}

unsigned int
CMAEvolutionStrategyCore::DefaultPopulationSize(unsigned int n)
{
  return 4u + static_cast<unsigned int>(std::floor(3.0 * std::log(static_cast<double>(std::max(1u, n)))));
}

void
CMAEvolutionStrategyCore::CheckSettings(const VectorType & x0, const Settings & s)
{
  const Eigen::Index n = x0.size();
  if (n < 1)
  {
    throw std::invalid_argument("CMA-ES: the start point has no parameters");
  }
  if (!x0.allFinite())
  {
    throw std::invalid_argument("CMA-ES: the start point has non-finite entries");
  }
  if (!(s.Sigma0 > 0.0) || !std::isfinite(s.Sigma0))
  {
    throw std::invalid_argument("CMA-ES: Sigma0 must be finite and > 0");
  }
  if (s.PopulationSize == 1)
  {
    throw std::invalid_argument("CMA-ES: the population size must be >= 2 (or 0 for the default)");
  }
  if (!(s.IPOPFactor >= 1.0))
  {
    throw std::invalid_argument("CMA-ES: IPOPFactor must be >= 1");
  }
  const bool hasL = s.LowerBounds.size() != 0;
  const bool hasU = s.UpperBounds.size() != 0;
  if (hasL != hasU || (hasL && (s.LowerBounds.size() != n || s.UpperBounds.size() != n)))
  {
    throw std::invalid_argument("CMA-ES: lower and upper bounds must both be empty or both have one entry per "
                                "parameter");
  }
  if (hasL)
  {
    for (Eigen::Index i = 0; i < n; ++i)
    {
      const double l = s.LowerBounds[i];
      const double u = s.UpperBounds[i];
      if (std::isnan(l) || std::isnan(u) || !(l < u))
      {
        std::ostringstream os;
        os << "CMA-ES: bounds of parameter " << i << " are not an interval (lower " << l << ", upper " << u << ")";
        throw std::invalid_argument(os.str());
      }
      if (x0[i] < l || x0[i] > u)
      {
        std::ostringstream os;
        os << "CMA-ES: the start point's parameter " << i << " = " << x0[i] << " is outside [" << l << ", " << u << "]";
        throw std::invalid_argument(os.str());
      }
    }
  }
}

CMAEvolutionStrategyCore::VectorType
CMAEvolutionStrategyCore::ApplyBounds(const VectorType & x, const VectorType & lower, const VectorType & upper)
{
  if (lower.size() == 0)
  {
    return x;
  }
  VectorType y = x;
  for (Eigen::Index i = 0; i < x.size(); ++i)
  {
    const double l = lower[i];
    const double u = upper[i];
    if (x[i] >= l && x[i] <= u)
    {
      continue;
    }
    if (std::isinf(l) && std::isinf(u))
    {
      continue;
    }
    if (std::isinf(u)) // only a lower bound: mirror
    {
      y[i] = l + (l - x[i]);
    }
    else if (std::isinf(l)) // only an upper bound: mirror
    {
      y[i] = u - (x[i] - u);
    }
    else
    {
      const double w = u - l;
      double       t = std::fmod((x[i] - l) / w, 2.0);
      if (t < 0.0)
      {
        t += 2.0;
      }
      if (t > 1.0)
      {
        t = 2.0 - t;
      }
      y[i] = std::min(u, std::max(l, l + w * t));
    }
  }
  return y;
}

bool
CMAEvolutionStrategyCore::IsInside(const VectorType & x) const
{
  for (Eigen::Index i = 0; i < x.size(); ++i)
  {
    if (!(x[i] >= m_Settings.LowerBounds[i] && x[i] <= m_Settings.UpperBounds[i]))
    {
      return false;
    }
  }
  return true;
}

double
CMAEvolutionStrategyCore::Uniform()
{
  // 53 random bits -> [0, 1)
  return static_cast<double>(m_RNG() >> 11) * (1.0 / 9007199254740992.0);
}

double
CMAEvolutionStrategyCore::Normal()
{
  if (m_HasSpareNormal)
  {
    m_HasSpareNormal = false;
    return m_SpareNormal;
  }
  double u1 = 0.0;
  do
  {
    u1 = Uniform();
  } while (u1 <= 0.0);
  const double u2 = Uniform();
  const double r = std::sqrt(-2.0 * std::log(u1));
  m_SpareNormal = r * std::sin(2.0 * kPi * u2);
  m_HasSpareNormal = true;
  return r * std::cos(2.0 * kPi * u2);
}

void
CMAEvolutionStrategyCore::Initialize(const VectorType & mean,
                                     double             sigma,
                                     unsigned int       lambda,
                                     const Settings &   settings)
{
  CheckSettings(mean, settings);
  if (lambda < 2)
  {
    throw std::invalid_argument("CMA-ES: the population size must be >= 2");
  }
  if (!(sigma > 0.0))
  {
    throw std::invalid_argument("CMA-ES: sigma must be > 0");
  }
  m_Settings = settings;
  m_N = static_cast<unsigned int>(mean.size());
  const double n = m_N;
  m_Lambda = lambda;
  m_Mu = lambda / 2;

  // Weights (tutorial eq. 49-53).
  std::vector<double> wp(lambda);
  for (unsigned int i = 0; i < lambda; ++i)
  {
    wp[i] = std::log((lambda + 1.0) / 2.0) - std::log(i + 1.0);
  }
  double sp = 0.0, sp2 = 0.0, sn = 0.0, sn2 = 0.0;
  for (unsigned int i = 0; i < lambda; ++i)
  {
    if (i < m_Mu)
    {
      sp += wp[i];
      sp2 += wp[i] * wp[i];
    }
    else
    {
      sn += wp[i];
      sn2 += wp[i] * wp[i];
    }
  }
  m_MuEff = sp * sp / sp2;
  const double muEffMinus = sn2 > 0.0 ? sn * sn / sn2 : 0.0;

  const double alphaCov = 2.0;
  m_C1 = alphaCov / ((n + 1.3) * (n + 1.3) + m_MuEff);
  m_CMu = std::min(1.0 - m_C1,
                   alphaCov * (m_MuEff - 2.0 + 1.0 / m_MuEff) / ((n + 2.0) * (n + 2.0) + alphaCov * m_MuEff / 2.0));
  m_CSigma = (m_MuEff + 2.0) / (n + m_MuEff + 5.0);
  m_DSigma = 1.0 + 2.0 * std::max(0.0, std::sqrt((m_MuEff - 1.0) / (n + 1.0)) - 1.0) + m_CSigma;
  m_CC = (4.0 + m_MuEff / n) / (n + 4.0 + 2.0 * m_MuEff / n);
  m_ChiN = std::sqrt(n) * (1.0 - 1.0 / (4.0 * n) + 1.0 / (21.0 * n * n));

  double posSum = 0.0, negSum = 0.0;
  for (double w : wp)
  {
    (w >= 0.0 ? posSum : negSum) += std::abs(w);
  }
  double alphaMinus = std::numeric_limits<double>::infinity();
  if (m_CMu > 0.0)
  {
    alphaMinus =
      std::min({ 1.0 + m_C1 / m_CMu, 1.0 + 2.0 * muEffMinus / (m_MuEff + 2.0), (1.0 - m_C1 - m_CMu) / (n * m_CMu) });
  }
  else
  {
    alphaMinus = 0.0;
  }
  m_Weights.assign(lambda, 0.0);
  for (unsigned int i = 0; i < lambda; ++i)
  {
    m_Weights[i] = wp[i] >= 0.0 ? wp[i] / posSum : (negSum > 0.0 ? alphaMinus * wp[i] / negSum : 0.0);
  }

  m_Mean = mean;
  m_Sigma = sigma;
  m_Sigma0 = sigma;
  m_C = MatrixType::Identity(m_N, m_N);
  m_B = MatrixType::Identity(m_N, m_N);
  m_D = VectorType::Ones(m_N);
  m_PSigma = VectorType::Zero(m_N);
  m_PC = VectorType::Zero(m_N);
  m_Generation = 0;
  m_TolX = settings.TolX < 0.0 ? 1e-12 * settings.Sigma0 : settings.TolX;
  m_FunHistTerm = 10 + static_cast<unsigned int>(std::ceil(30.0 * n / lambda));
  m_FunHist.clear();
  m_BestHistory.clear();
  m_MedianHistory.clear();
  m_Genotypes.assign(lambda, VectorType::Zero(m_N));
  m_Phenotypes.assign(lambda, VectorType::Zero(m_N));
  m_RNG.seed(settings.Seed);
  m_HasSpareNormal = false;
}

void
CMAEvolutionStrategyCore::UpdateEigen()
{
  m_C = 0.5 * (m_C + m_C.transpose());
  Eigen::SelfAdjointEigenSolver<MatrixType> es(m_C);
  VectorType                                d2 = es.eigenvalues();
  m_B = es.eigenvectors();
  for (Eigen::Index i = 0; i < d2.size(); ++i)
  {
    if (!(d2[i] > 1e-300))
    {
      d2[i] = 1e-300;
    }
  }
  m_D = d2.cwiseSqrt();
}

const std::vector<CMAEvolutionStrategyCore::VectorType> &
CMAEvolutionStrategyCore::Ask()
{
  VectorType       z(m_N);
  const MatrixType BD = m_B * m_D.asDiagonal();
  for (unsigned int k = 0; k < m_Lambda; ++k)
  {
    const bool   bounded = m_Settings.LowerBounds.size() != 0;
    const bool   resample = bounded && m_Settings.BoundHandling == BoundHandlingType::Resample;
    unsigned int draws = 0;
    for (;;)
    {
      for (unsigned int i = 0; i < m_N; ++i)
      {
        z[i] = Normal();
      }
      m_Genotypes[k] = m_Mean + m_Sigma * (BD * z);
      ++draws;
      if (!resample || draws >= m_Settings.MaxResamplings || IsInside(m_Genotypes[k]))
      {
        break;
      }
    }
    m_Phenotypes[k] = ApplyBounds(m_Genotypes[k], m_Settings.LowerBounds, m_Settings.UpperBounds);
    if (resample)
    {
      // The distribution is adapted with the feasible points themselves, so
      // the mean (a convex combination) never leaves the box.
      m_Genotypes[k] = m_Phenotypes[k];
    }
  }
  return m_Phenotypes;
}

void
CMAEvolutionStrategyCore::Tell(const std::vector<double> & rawValues)
{
  if (rawValues.size() != m_Lambda)
  {
    throw std::invalid_argument("CMA-ES: Tell() needs one value per member of the last Ask()");
  }
  const double        n = m_N;
  std::vector<double> values(rawValues.size());
  std::transform(rawValues.begin(), rawValues.end(), values.begin(), Sanitize);
  std::vector<unsigned int> order(m_Lambda);
  std::iota(order.begin(), order.end(), 0u);
  std::stable_sort(order.begin(), order.end(), [&](unsigned int a, unsigned int b) { return values[a] < values[b]; });
  ++m_Generation;

  // History for the stopping tests.
  m_FunHist.push_back(values[order.front()]);
  m_FunHist.push_back(values[order.back()]);
  while (m_FunHist.size() > 2 * m_FunHistTerm)
  {
    m_FunHist.erase(m_FunHist.begin(), m_FunHist.begin() + 2);
  }
  m_BestHistory.push_back(values[order.front()]);
  m_MedianHistory.push_back(values[order[m_Lambda / 2]]);

  // Selection and recombination (eq. 38-41).
  std::vector<VectorType> y(m_Lambda);
  for (unsigned int k = 0; k < m_Lambda; ++k)
  {
    y[k] = (m_Genotypes[order[k]] - m_Mean) / m_Sigma;
  }
  VectorType yw = VectorType::Zero(m_N);
  for (unsigned int k = 0; k < m_Mu; ++k)
  {
    yw += m_Weights[k] * y[k];
  }
  m_Mean += m_Sigma * yw; // c_m = 1

  // C^{-1/2} = B D^{-1} B^T
  const MatrixType invSqrtC = m_B * m_D.cwiseInverse().asDiagonal() * m_B.transpose();

  // Step-size control (eq. 43-44).
  m_PSigma = (1.0 - m_CSigma) * m_PSigma + std::sqrt(m_CSigma * (2.0 - m_CSigma) * m_MuEff) * (invSqrtC * yw);
  const double normPS = m_PSigma.norm();
  m_Sigma *= std::exp(std::min(1.0, (m_CSigma / m_DSigma) * (normPS / m_ChiN - 1.0)));

  // Covariance adaptation (eq. 45-47).
  const double hsLeft = normPS / std::sqrt(1.0 - std::pow(1.0 - m_CSigma, 2.0 * (m_Generation + 1)));
  const double hSigma = hsLeft < (1.4 + 2.0 / (n + 1.0)) * m_ChiN ? 1.0 : 0.0;
  m_PC = (1.0 - m_CC) * m_PC + hSigma * std::sqrt(m_CC * (2.0 - m_CC) * m_MuEff) * yw;
  const double deltaH = (1.0 - hSigma) * m_CC * (2.0 - m_CC);
  double       sumW = 0.0;
  for (double w : m_Weights)
  {
    sumW += w;
  }
  MatrixType rankMu = MatrixType::Zero(m_N, m_N);
  for (unsigned int k = 0; k < m_Lambda; ++k)
  {
    double w = m_Weights[k];
    if (w < 0.0)
    {
      const double nrm2 = (invSqrtC * y[k]).squaredNorm();
      w *= n / std::max(nrm2, 1e-300);
    }
    if (w != 0.0)
    {
      rankMu.noalias() += w * (y[k] * y[k].transpose());
    }
  }
  m_C = (1.0 + m_C1 * deltaH - m_C1 - m_CMu * sumW) * m_C + m_C1 * (m_PC * m_PC.transpose()) + m_CMu * rankMu;

  // Flat fitness: escape by increasing the step size (tutorial, B.3).
  const unsigned int kth =
    std::min<unsigned int>(m_Lambda - 1, static_cast<unsigned int>(std::ceil(0.1 + m_Lambda / 4.0)));
  if (values[order[0]] == values[order[kth]])
  {
    m_Sigma *= std::exp(0.2 + m_CSigma / m_DSigma);
  }
  UpdateEigen();
}

CMAEvolutionStrategyCore::StopReason
CMAEvolutionStrategyCore::TestLocalStop() const
{
  if (m_Generation == 0)
  {
    return StopReason::None;
  }
  const double n = m_N;
  // TolFun
  if (m_Generation >= m_FunHistTerm && !m_FunHist.empty())
  {
    const auto mm = std::minmax_element(m_FunHist.begin(), m_FunHist.end());
    if (std::isfinite(*mm.first) && std::isfinite(*mm.second) && *mm.second - *mm.first < m_Settings.TolFun)
    {
      return StopReason::TolFun;
    }
  }
  // TolX
  bool tolx = true;
  for (unsigned int i = 0; i < m_N && tolx; ++i)
  {
    tolx = m_Sigma * std::sqrt(m_C(i, i)) < m_TolX && m_Sigma * std::abs(m_PC[i]) < m_TolX;
  }
  if (tolx)
  {
    return StopReason::TolX;
  }
  // TolUpSigma (divergence)
  if (m_Sigma * m_D.maxCoeff() > m_Settings.TolUpSigma * m_Sigma0)
  {
    return StopReason::TolUpSigma;
  }
  // Condition of C
  const double cond = (m_D.maxCoeff() / m_D.minCoeff());
  if (cond * cond > m_Settings.MaxCondition)
  {
    return StopReason::ConditionCov;
  }
  // No effect along a coordinate
  for (unsigned int i = 0; i < m_N; ++i)
  {
    if (m_Mean[i] == m_Mean[i] + 0.2 * m_Sigma * std::sqrt(m_C(i, i)))
    {
      return StopReason::NoEffectCoord;
    }
  }
  // No effect along one principal axis (cycled through, as pycma does)
  {
    const unsigned int i = static_cast<unsigned int>(m_Generation % m_N);
    const VectorType   shifted = m_Mean + 0.1 * m_Sigma * m_D[i] * m_B.col(i);
    if ((shifted.array() == m_Mean.array()).all())
    {
      return StopReason::NoEffectAxis;
    }
  }
  // Stagnation
  if (m_Settings.EnableStagnation)
  {
    const size_t minWindow = 120 + static_cast<size_t>(std::ceil(30.0 * n / m_Lambda));
    const size_t g = m_BestHistory.size();
    if (g >= minWindow)
    {
      const size_t        window = std::max(minWindow, static_cast<size_t>(0.2 * g));
      const size_t        start = g - std::min(g, window);
      const size_t        part = std::max<size_t>(1, (g - start) / 5);
      std::vector<double> firstB(m_BestHistory.begin() + start, m_BestHistory.begin() + start + part);
      std::vector<double> lastB(m_BestHistory.end() - part, m_BestHistory.end());
      std::vector<double> firstM(m_MedianHistory.begin() + start, m_MedianHistory.begin() + start + part);
      std::vector<double> lastM(m_MedianHistory.end() - part, m_MedianHistory.end());
      if (MedianOf(lastB) >= MedianOf(firstB) && MedianOf(lastM) >= MedianOf(firstM))
      {
        return StopReason::Stagnation;
      }
    }
  }
  return StopReason::None;
}

CMAEvolutionStrategyCore::Result
CMAEvolutionStrategyCore::Minimize(const BatchFunctionType &     f,
                                   const VectorType &            x0,
                                   const Settings &              settings,
                                   const IterationCallbackType & callback)
{
  CheckSettings(x0, settings);
  if (!f)
  {
    throw std::invalid_argument("CMA-ES: no cost function");
  }
  const unsigned int n = static_cast<unsigned int>(x0.size());
  Result             result;
  result.BestPoint = x0;
  unsigned int lambda = settings.PopulationSize != 0 ? settings.PopulationSize : DefaultPopulationSize(n);

  bool allFinite =
    settings.LowerBounds.size() != 0 && settings.LowerBounds.allFinite() && settings.UpperBounds.allFinite();
  // Restart means come from their own stream so that the first run does not
  // depend on the number of restarts.
  std::mt19937_64 restartRNG(settings.Seed ^ 0x9E3779B97F4A7C15ULL);

  std::vector<double> values;
  StopReason          reason = StopReason::None;
  for (unsigned int run = 0; run <= settings.NumberOfRestarts; ++run)
  {
    VectorType mean = x0;
    if (run > 0 && allFinite)
    {
      for (unsigned int i = 0; i < n; ++i)
      {
        const double u = static_cast<double>(restartRNG() >> 11) * (1.0 / 9007199254740992.0);
        mean[i] = settings.LowerBounds[i] + u * (settings.UpperBounds[i] - settings.LowerBounds[i]);
      }
    }
    Settings runSettings = settings;
    runSettings.Seed = settings.Seed + 1000003ULL * run;
    this->Initialize(mean, settings.Sigma0, lambda, runSettings);
    ++result.Runs;
    reason = StopReason::None;
    while (reason == StopReason::None)
    {
      if (settings.MaxEvaluations != 0 && result.Evaluations + m_Lambda > settings.MaxEvaluations)
      {
        reason = StopReason::MaxEvaluations;
        break;
      }
      const std::vector<VectorType> & pop = this->Ask();
      values.assign(pop.size(), 0.0);
      f(pop, values);
      if (values.size() != pop.size())
      {
        throw std::runtime_error("CMA-ES: the cost function returned the wrong number of values");
      }
      result.Evaluations += pop.size();
      double genBest = std::numeric_limits<double>::infinity();
      for (size_t k = 0; k < pop.size(); ++k)
      {
        const double v = Sanitize(values[k]);
        genBest = std::min(genBest, v);
        if (v < result.BestValue)
        {
          result.BestValue = v;
          result.BestPoint = pop[k];
        }
      }
      this->Tell(values);
      ++result.Generations;
      if (callback)
      {
        IterationInfo info;
        info.Generation = m_Generation;
        info.TotalGenerations = result.Generations;
        info.Run = run;
        info.PopulationSize = m_Lambda;
        info.Evaluations = result.Evaluations;
        info.Sigma = m_Sigma;
        info.GenerationBestValue = genBest;
        info.BestValue = result.BestValue;
        info.BestPoint = &result.BestPoint;
        info.Mean = &m_Mean;
        if (!callback(info))
        {
          reason = StopReason::UserRequest;
          break;
        }
      }
      if (result.BestValue <= settings.TargetValue)
      {
        reason = StopReason::TargetValue;
        break;
      }
      if (settings.MaxIterationsPerRun != 0 && m_Generation >= settings.MaxIterationsPerRun)
      {
        reason = StopReason::MaxIterations;
        break;
      }
      reason = this->TestLocalStop();
    }
    if (reason == StopReason::MaxEvaluations || reason == StopReason::TargetValue || reason == StopReason::UserRequest)
    {
      break;
    }
    lambda = static_cast<unsigned int>(std::ceil(lambda * settings.IPOPFactor));
  }
  result.Reason = reason;
  std::ostringstream os;
  os << "CMA-ES stopped: " << StopReasonToString(reason) << " after " << result.Runs << " run(s), "
     << result.Generations << " generations, " << result.Evaluations << " evaluations; best value " << result.BestValue;
  result.Description = os.str();
  return result;
}
} // namespace spinereg
} // namespace itk
