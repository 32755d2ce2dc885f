/*=========================================================================
 *
 *  SpineReg: evaluations-to-target of SpineReg's CMA-ES core on the
 *  standard test problems, for the comparison with python3-cmaes
 *  (compare_cmaes.py drives both and prints the ratio table).
 *
 *  Usage: spineregCMAESEvaluationsToTarget <problem> <n> <seed> [target] [budget]
 *  problem: sphere | ellipsoid | rosenbrock | rastrigin
 *  Prints one line: "<evaluations> <best value> <runs>"; evaluations is the
 *  number of the first evaluation whose value is <= target (or all
 *  evaluations made when the target was not reached).
 *
 *=========================================================================*/
#include "spineregCMAESProblems.h"

#include <cstdlib>
#include <iomanip>
#include <iostream>
#include <string>

int
main(int argc, char * argv[])
{
  if (argc < 4)
  {
    std::cerr << "Usage: " << argv[0] << " <sphere|ellipsoid|rosenbrock|rastrigin> <n> <seed> [target] [budget]\n";
    return EXIT_FAILURE;
  }
  const std::string   name = argv[1];
  const int           n = std::atoi(argv[2]);
  const unsigned long seed = std::strtoul(argv[3], nullptr, 10);
  const double        target = argc > 4 ? std::atof(argv[4]) : 1e-8;
  const double        budget = argc > 5 ? std::atof(argv[5]) : 1e6;
  try
  {
    const spinereg_cmaes_problems::Problem            p = spinereg_cmaes_problems::MakeProblem(name, n);
    itk::spinereg::CMAEvolutionStrategyCore::Settings s = p.Settings;
    s.Seed = seed;
    s.TargetValue = target;
    s.MaxEvaluations = static_cast<std::uint64_t>(budget);
    // Count evaluations member by member up to the first value <= target,
    // as the Python reference does (not rounded up to a whole generation).
    std::uint64_t count = 0, firstHit = 0;
    auto          counted = [&](const std::vector<spinereg_cmaes_problems::Vector> & pts, std::vector<double> & v) {
      p.Batch(pts, v);
      for (double value : v)
      {
        ++count;
        if (firstHit == 0 && value <= target)
        {
          firstHit = count;
        }
      }
    };
    itk::spinereg::CMAEvolutionStrategyCore core;
    const auto                              r = core.Minimize(counted, p.X0, s);
    std::cout << (firstHit != 0 ? firstHit : r.Evaluations) << " " << std::setprecision(10) << r.BestValue << " "
              << r.Runs << std::endl;
  }
  catch (const std::exception & e)
  {
    std::cerr << "Error: " << e.what() << std::endl;
    return EXIT_FAILURE;
  }
  return EXIT_SUCCESS;
}
