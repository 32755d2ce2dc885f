#!/usr/bin/python3
"""Evaluations-to-target: SpineReg's CMA-ES core against python3-cmaes.

Both solve the same problems (Modules/Optimizers/test/spineregCMAESProblems.h defines them for the
C++ side; PROBLEMS below for the Python side) from the same start point and
step size, with the default population, until the first value <= TARGET.
Rastrigin uses bounds [-5.12, 5.12] and IPOP restarts (population x2, a new
mean uniform in the box) in both. The table gives, per problem and n, the
median over the seeds of each side's evaluations and the ratio ours/reference
(< 1: we need fewer). Reference runs that do not reach the target within the
budget count as the budget.

Usage: compare_cmaes.py <path to spineregCMAESEvaluationsToTarget> [--quick]
  --quick: n = 6 only, sphere/ellipsoid/rosenbrock, 3 seeds (the CTest check);
           fails when a median ratio exceeds 1.25.
Exit code 77 when python3-cmaes or numpy is missing (CTest: skipped).
"""
import math
import statistics
import subprocess
import sys

try:
    import numpy as np
    from cmaes import CMA
except ImportError as e:  # pragma: no cover
    print("SKIP: python3-cmaes / python3-numpy not installed (%s); apt-get install python3-cmaes python3-numpy" % e)
    sys.exit(77)

TARGET = 1e-8


def sphere(x):
    return float(np.dot(x, x))


def ellipsoid(x):
    n = len(x)
    w = 10.0 ** (6.0 * np.arange(n) / (n - 1))
    return float(np.dot(w, x * x))


def rosenbrock(x):
    return float(np.sum(100.0 * (x[:-1] ** 2 - x[1:]) ** 2 + (x[:-1] - 1.0) ** 2))


def rastrigin(x):
    return float(10.0 * len(x) + np.sum(x * x - 10.0 * np.cos(2.0 * math.pi * x)))


# name: (function, x0 value, sigma0, bounded, restarts)
PROBLEMS = {
    "sphere": (sphere, 3.0, 2.0, False, 0),
    "ellipsoid": (ellipsoid, 3.0, 2.0, False, 0),
    "rosenbrock": (rosenbrock, 0.0, 0.5, False, 0),
    "rastrigin": (rastrigin, 3.0, 2.0, True, 9),
}


def reference(name, n, seed, budget):
    f, x0v, sigma, bounded, restarts = PROBLEMS[name]
    rng = np.random.RandomState(seed + 12345)
    bounds = np.array([[-5.12, 5.12]] * n) if bounded else None
    mean = np.full(n, x0v)
    popsize = None
    evals = 0
    for run in range(restarts + 1):
        opt = CMA(mean=mean, sigma=sigma, bounds=bounds, seed=seed * 1000 + run, population_size=popsize)
        while True:
            sols = []
            for _ in range(opt.population_size):
                x = opt.ask()
                v = f(x)
                evals += 1
                if v <= TARGET:
                    return evals
                sols.append((x, v))
            opt.tell(sols)
            if evals >= budget:
                return budget
            if opt.should_stop():
                break
        popsize = opt.population_size * 2
        if bounded:
            mean = bounds[:, 0] + rng.rand(n) * (bounds[:, 1] - bounds[:, 0])
    return budget


def ours(exe, name, n, seed, budget):
    out = subprocess.run([exe, name, str(n), str(seed), str(TARGET), str(budget)], check=True,
                         capture_output=True, text=True).stdout.split()
    evals, best = int(out[0]), float(out[1])
    return evals if best <= TARGET else budget


def main():
    if len(sys.argv) < 2:
        print(__doc__)
        return 2
    exe = sys.argv[1]
    quick = "--quick" in sys.argv
    cases = [(p, n) for p in ("sphere", "ellipsoid", "rosenbrock", "rastrigin") for n in (6, 18)]
    seeds = range(1, 11)
    if quick:
        cases = [(p, 6) for p in ("sphere", "ellipsoid", "rosenbrock")]
        seeds = range(1, 4)
    print("| problem | n | ours (median evals) | python3-cmaes (median evals) | ratio ours/ref | ours solved | ref solved |")
    print("|---|---|---|---|---|---|---|")
    worst = 0.0
    for name, n in cases:
        budget = 2000000 if name == "rastrigin" else 200000
        a = [ours(exe, name, n, s, budget) for s in seeds]
        b = [reference(name, n, s, budget) for s in seeds]
        ma, mb = statistics.median(a), statistics.median(b)
        ratio = ma / mb
        worst = max(worst, ratio)
        print("| %s | %d | %.0f | %.0f | %.3f | %d/%d | %d/%d |" % (
            name, n, ma, mb, ratio, sum(x < budget for x in a), len(a), sum(x < budget for x in b), len(b)))
        sys.stdout.flush()
    if quick and worst > 1.25:
        print("FAIL: a median ratio exceeds 1.25")
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
