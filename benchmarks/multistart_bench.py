"""Multistart benchmark: 64 starts of the article's case on 2 workers.

Prints wall time, starts per minute, failures and distinct optima (exploring
and refined), beside one plain identification from the problem's own guess run
in the same process as the baseline. Run from the repository root:

    python benchmarks/multistart_bench.py [--starts 64] [--workers 2] [--seed 0]

Target (performance issue, the 2-core CI machine): 64 starts plus the guess in
under 60 s, failures counted as before. The development machine runs this problem
about 3.1 times slower than CI; the line printed says which machine it was met on.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time

from airspring import load_problem
from airspring.fit.identification import identify
from airspring.fit.multistart import multistart
from airspring.runtime import prepare_process


def main() -> None:
    prepare_process()  # as the command does (airspring.runtime); the forked workers inherit it
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--starts", type=int, default=64)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", help="write the figures to this file")
    parser.add_argument("--exact-retry", action="store_true",
                        help="exploring starts that fail with Gauss-Newton are redone exactly (multistart.exact_retry)")
    arguments = parser.parse_args()
    problem = load_problem(None)
    if arguments.exact_retry:
        problem = problem.with_options(multistart={"exact_retry": True})
    print(f"multistart benchmark: {problem.source}, {arguments.starts} starts + the guess, {arguments.workers} workers, "
          f"exact retry {problem.multistart.exact_retry}, "
          f"{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f}")

    clock = time.perf_counter()
    single = identify(problem)
    single_seconds = time.perf_counter() - clock
    print(f"baseline, one identification from the guess: {single_seconds:.1f} s, J = {single.objective:.6e}, {single.status}")

    clock = time.perf_counter()
    run = multistart(problem, starts=arguments.starts, seed=arguments.seed, workers=arguments.workers)
    wall = time.perf_counter() - clock
    explore_seconds = [o.seconds for o in run.outcomes]
    figures = {
        "wall_seconds": wall,
        "starts": len(run.outcomes),
        "starts_per_minute": len(run.outcomes) / wall * 60,
        "failures": len(run.failures),
        "failure_statuses": sorted({o.status for o in run.failures}),
        "median_start_seconds": statistics.median(explore_seconds),
        "exploration_optima": len(run.exploration_optima),
        "distinct_optima": len(run.optima),
        "optima": [{"objective": o.objective, "starts": o.count, "coefficients": o.coefficients} for o in run.optima],
        "best_objective": None if run.best is None else run.best.objective,
        "single_objective": single.objective,
        "single_seconds": single_seconds,
        "target_met": wall < 60.0,
    }
    print(f"wall {wall:.1f} s for {len(run.outcomes)} starts ({figures['starts_per_minute']:.1f} starts/min; "
          f"median {figures['median_start_seconds']:.1f} s per exploring start)")
    print(f"failures: {len(run.failures)} {figures['failure_statuses']}")
    print(f"distinct optima: {len(run.exploration_optima)} while exploring, {len(run.optima)} after refinement")
    for optimum in run.optima:
        c = optimum.coefficients
        print(f"  J = {optimum.objective:.6e} from {optimum.count} starts: C_z1 {c['C_z1']:.5g}, C_z2 {c['C_z2']:.5g}, "
              f"M {c['M']:.4g}, b_z {c['b_z']:.5g}")
    best = figures["best_objective"]
    if best is not None:
        print(f"best multistart J = {best:.6e} against {single.objective:.6e} from the guess alone "
              f"({(best / single.objective - 1) * 100:+.3f} %)")
    print(f"target: {arguments.starts} starts + the guess in under 60 s on 2 workers: "
          f"{'met' if figures['target_met'] else 'NOT met'} on this machine ({wall:.1f} s)")
    if arguments.json:
        with open(arguments.json, "w") as stream:
            json.dump(figures, stream, indent=1)


if __name__ == "__main__":
    main()
