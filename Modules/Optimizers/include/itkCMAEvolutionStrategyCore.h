/*=========================================================================
 *
 *  SpineReg: spine CT registration to X-ray and ultrasound, as ITK classes.
 *
 *=========================================================================*/
#ifndef itkCMAEvolutionStrategyCore_h
#define itkCMAEvolutionStrategyCore_h

#include "SpineRegOptimizersExport.h"

#include <Eigen/Core>

#include <cstdint>
#include <functional>
#include <limits>
#include <random>
#include <string>
#include <vector>

namespace itk
{
namespace spinereg
{
/** \brief Pure numerical (mu/mu_w, lambda)-CMA-ES on Eigen, with no ITK dependency.
 *
 * Formulation: N. Hansen, "The CMA Evolution Strategy: A Tutorial",
 * arXiv:1604.00772 (2016 version), Table 1 and Appendix A, followed line by
 * line: log weights w'_i = ln((lambda+1)/2) - ln i for ALL lambda members
 * (the positive half normalised to sum 1, the negative half scaled by
 * min(alpha_mu^-, alpha_mueff^-, alpha_posdef^-), i.e. "active" CMA),
 * c_sigma = (mu_eff+2)/(n+mu_eff+5),
 * d_sigma = 1 + 2 max(0, sqrt((mu_eff-1)/(n+1)) - 1) + c_sigma,
 * c_c = (4+mu_eff/n)/(n+4+2mu_eff/n), c_1 = 2/((n+1.3)^2+mu_eff),
 * c_mu = min(1-c_1, 2(mu_eff-2+1/mu_eff)/((n+2)^2+mu_eff)) (eq. 57 with alpha_cov = 2), c_m = 1,
 * cumulative step-size adaptation with the h_sigma stall of the rank-one path.
 * Why this one: it is the reference formulation of the algorithm's author, the
 * one the independent Python package "cmaes" (CyberAgent) implements, so the
 * two can be compared evaluation for evaluation; active weights help on
 * ill-conditioned problems (registration cost functions mixing mm and rad).
 *
 * Default population lambda = 4 + floor(3 ln n); IPOP restarts
 * (Auger & Hansen, CEC 2005) multiply lambda by IPOPFactor (2) after each
 * local stop; the restart mean is drawn uniformly inside the box when every
 * bound is finite, otherwise it is the initial mean again.
 *
 * Box bounds (two documented methods; every evaluated point is feasible and
 * each generation costs exactly lambda evaluations, no penalty term):
 *  - Resample (default): a member is redrawn from N(m, sigma^2 C) until it
 *    falls inside the box (at most MaxResamplings draws, then the reflection
 *    below of the last draw); the distribution is updated with the feasible
 *    points themselves, so the mean stays in the box. This is truncated
 *    sampling, as python3-cmaes does (it clips after 100 draws). Random draws
 *    only, so determinism is kept. Known limitation: when the optimum lies
 *    ON a bound, the truncated distribution stalls a little inside it (the
 *    step size grows while the mean cannot cross); use Reflect there.
 *  - Reflect: the sampled (genotype) point x is mapped by a periodic
 *    reflection ("triangle wave") T_i(x) = l + (u-l) tri((x-l)/(u-l)),
 *    tri(t) = t mod 2 for t mod 2 <= 1 else 2 - (t mod 2); T is continuous,
 *    the identity inside the box; the distribution is adapted in genotype
 *    space, as with pycma's BoundTransform. It converges onto active bounds,
 *    but measured worse on bounded Rastrigin (n = 18: median 313k against
 *    144k evaluations; the mirrored copies of the landscape break its global
 *    structure), hence not the default.
 * The best point reported is always the feasible (evaluated) point.
 *
 * Stopping criteria (per run; a local stop triggers an IPOP restart while
 * restarts and evaluations remain): TolFun (range of best and worst values
 * over the last 10 + ceil(30 n / lambda) generations below TolFun), TolX
 * (sigma sqrt(C_ii) and sigma |p_c,i| below TolX for all i), TolUpSigma
 * (divergence: sigma max(D) > TolUpSigma * sigma0), Stagnation (median of the
 * last 20 % of best values not better than the median of the first 20 % in a
 * window of at least 120 + 30 n / lambda generations), ConditionCov (cond(C)
 * > MaxCondition), NoEffectCoord / NoEffectAxis (adding 0.2 sigma sqrt(C_ii),
 * or 0.1 sigma along a principal axis, leaves the mean unchanged). Global
 * stops: MaxEvaluations, TargetValue reached, callback request.
 *
 * Determinism: one std::mt19937_64 seeded with Seed, normals by Box-Muller on
 * its 53-bit uniforms (not std::normal_distribution, whose algorithm varies
 * between standard libraries); members are ranked by (value, index), NaN
 * counts as +infinity. Given the same values, the run is bitwise repeatable.
 *
 * \ingroup SpineRegOptimizers
 */
class SpineRegOptimizers_EXPORT CMAEvolutionStrategyCore
{
public:
  using VectorType = Eigen::VectorXd;
  using MatrixType = Eigen::MatrixXd;
  /** Evaluates values[k] = f(points[k]); points are feasible phenotypes. */
  using BatchFunctionType = std::function<void(const std::vector<VectorType> & points, std::vector<double> & values)>;

  /** Why a run (or the whole optimisation) stopped. */
  enum class StopReason
  {
    None,
    MaxEvaluations,
    MaxIterations,
    TargetValue,
    TolFun,
    TolX,
    TolUpSigma,
    Stagnation,
    ConditionCov,
    NoEffectCoord,
    NoEffectAxis,
    UserRequest
  };

  /** How box bounds are enforced (see the class comment). */
  enum class BoundHandlingType
  {
    Resample,
    Reflect
  };

  /** Settings; every field has a usable default except the start point. */
  struct Settings
  {
    /** Initial step size (in the coordinates the function sees); > 0. */
    double Sigma0{ 0.3 };
    /** Population size of the first run; 0 = 4 + floor(3 ln n). */
    unsigned int PopulationSize{ 0 };
    /** Seed of the random generator. */
    std::uint64_t Seed{ 0 };
    /** Lower and upper bounds; empty = unbounded; +-inf entries allowed. */
    VectorType LowerBounds;
    VectorType UpperBounds;
    /** Bound handling; Resample by default. */
    BoundHandlingType BoundHandling{ BoundHandlingType::Resample };
    /** Resample: draws per member before falling back to the reflection. */
    unsigned int MaxResamplings{ 100 };
    /** Budget of function evaluations over all runs (0 = unlimited). */
    std::uint64_t MaxEvaluations{ 0 };
    /** Maximum generations per run (0 = unlimited). */
    std::uint64_t MaxIterationsPerRun{ 0 };
    /** Stop everything when a value <= TargetValue is seen. */
    double TargetValue{ -std::numeric_limits<double>::infinity() };
    /** See the class comment. TolX < 0 means 1e-12 * Sigma0. */
    double TolFun{ 1e-12 };
    double TolX{ -1.0 };
    double TolUpSigma{ 1e20 };
    double MaxCondition{ 1e14 };
    bool   EnableStagnation{ true };
    /** Number of IPOP restarts after the first run (0 = none). */
    unsigned int NumberOfRestarts{ 0 };
    /** Population multiplier at each restart. */
    double IPOPFactor{ 2.0 };
  };

  /** Per-generation report to the iteration callback. */
  struct IterationInfo
  {
    std::uint64_t      Generation{ 0 }; ///< generation within the current run (1-based)
    std::uint64_t      TotalGenerations{ 0 };
    unsigned int       Run{ 0 }; ///< 0 for the first run, then one per restart
    unsigned int       PopulationSize{ 0 };
    std::uint64_t      Evaluations{ 0 }; ///< function evaluations so far, all runs
    double             Sigma{ 0.0 };
    double             GenerationBestValue{ 0.0 };
    double             BestValue{ 0.0 }; ///< best value seen so far, all runs
    const VectorType * BestPoint{ nullptr };
    const VectorType * Mean{ nullptr }; ///< current mean (genotype)
  };
  /** Called after every generation; return false to stop (UserRequest). */
  using IterationCallbackType = std::function<bool(const IterationInfo &)>;

  /** Result of Minimize(). */
  struct Result
  {
    VectorType    BestPoint;
    double        BestValue{ std::numeric_limits<double>::infinity() };
    std::uint64_t Evaluations{ 0 };
    std::uint64_t Generations{ 0 };
    unsigned int  Runs{ 0 };
    StopReason    Reason{ StopReason::None };
    std::string   Description;
  };

  CMAEvolutionStrategyCore() = default;

  /** Checks settings against the start point; throws std::invalid_argument
   * with a clear message (n < 1, sigma <= 0, bad bounds, non-finite x0...).
   * \param x0 start point. \param settings the settings to check. */
  static void
  CheckSettings(const VectorType & x0, const Settings & settings);

  /** Runs CMA-ES with IPOP restarts from x0.
   * \param f batch cost function (exceptions propagate).
   * \param x0 start mean (inside the bounds).
   * \param settings see Settings.
   * \param callback optional, called after each generation. */
  Result
  Minimize(const BatchFunctionType &     f,
           const VectorType &            x0,
           const Settings &              settings,
           const IterationCallbackType & callback = IterationCallbackType());

  /** Text of a stop reason. */
  static std::string
  StopReasonToString(StopReason reason);

  /** Default population 4 + floor(3 ln n). \param n dimension. */
  static unsigned int
  DefaultPopulationSize(unsigned int n);

  /** The reflection T of the class comment. \param x genotype.
   * \param lower bounds (empty = none). \param upper bounds. */
  static VectorType
  ApplyBounds(const VectorType & x, const VectorType & lower, const VectorType & upper);

  // -- Ask/tell interface for one run (Minimize uses it) --

  /** Starts a run. \param mean start mean. \param sigma step size.
   * \param lambda population (>= 2). \param settings stop settings and bounds. */
  void
  Initialize(const VectorType & mean, double sigma, unsigned int lambda, const Settings & settings);
  /** Samples lambda genotypes; returns their feasible phenotypes. */
  const std::vector<VectorType> &
  Ask();
  /** Updates the distribution from the values of the last Ask(). \param values one per member. */
  void
  Tell(const std::vector<double> & values);
  /** The run's local stop test (None if it should go on). */
  StopReason
  TestLocalStop() const;

  const VectorType &
  GetMean() const
  {
    return m_Mean;
  }
  double
  GetSigma() const
  {
    return m_Sigma;
  }
  const MatrixType &
  GetCovariance() const
  {
    return m_C;
  }
  std::uint64_t
  GetGeneration() const
  {
    return m_Generation;
  }
  const std::vector<double> &
  GetWeights() const
  {
    return m_Weights;
  }
  double
  GetMuEff() const
  {
    return m_MuEff;
  }

private:
  void
  UpdateEigen();
  double
  Normal();
  double
  Uniform();
  bool
  IsInside(const VectorType & x) const;

  std::mt19937_64 m_RNG;
  bool            m_HasSpareNormal{ false };
  double          m_SpareNormal{ 0.0 };

  unsigned int        m_N{ 0 };
  unsigned int        m_Lambda{ 0 };
  unsigned int        m_Mu{ 0 };
  double              m_MuEff{ 0.0 };
  double              m_CC{ 0.0 };
  double              m_CSigma{ 0.0 };
  double              m_DSigma{ 0.0 };
  double              m_C1{ 0.0 };
  double              m_CMu{ 0.0 };
  double              m_ChiN{ 0.0 };
  double              m_Sigma0{ 0.0 };
  std::vector<double> m_Weights;

  VectorType    m_Mean;
  double        m_Sigma{ 0.0 };
  MatrixType    m_C;
  MatrixType    m_B;
  VectorType    m_D;
  VectorType    m_PSigma;
  VectorType    m_PC;
  std::uint64_t m_Generation{ 0 };

  Settings                m_Settings;
  double                  m_TolX{ 0.0 };
  std::vector<VectorType> m_Genotypes;
  std::vector<VectorType> m_Phenotypes;
  std::vector<double>     m_FunHist;     // best and worst of recent generations (ring)
  std::vector<double>     m_BestHistory; // best value per generation of this run
  std::vector<double>     m_MedianHistory;
  unsigned int            m_FunHistTerm{ 0 };
};
} // namespace spinereg
} // namespace itk

#endif
