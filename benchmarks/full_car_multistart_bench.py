"""Full-car multistart benchmark: 16 Latin-hypercube starts plus the guess on 2 workers (issue 27, item 5).

Runs :func:`airspring.fit.multistart.multistart` on ``problems/full_car.toml``
(4 s, front and rear GENSYS springs, 12 design parameters; each start explores
on the ``[multistart]`` mesh, the best distinct optima are refined on the full
mesh) and prints the wall time, how many exploring starts converged and failed
(with their statuses), the distinct optima while exploring and after
refinement, and the best refined objective. Run from the repository root:

    python benchmarks/full_car_multistart_bench.py [--starts 16] [--workers 2] [--seed 0] [--scheduler ADDR]

Target: under 10 minutes on the 2-core development machine.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time

from airspring.car.problem import load_full_car_problem
from airspring.fit.multistart import multistart
from airspring.runtime import prepare_process

#: Issue 27's target for 16 starts plus the guess on 2 workers (s).
TARGET_SECONDS = 600.0


def main() -> None:
    prepare_process()
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--starts", type=int, default=16)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--scheduler", help="a Dask scheduler address or 'local' (default: the local process pool)")
    parser.add_argument("--json", help="write the figures to this file")
    arguments = parser.parse_args()
    problem = load_full_car_problem()
    settings = problem.multistart
    print(f"full-car multistart benchmark: {problem.source}, {problem.horizon:g} s, {arguments.starts} starts + the "
          f"guess, {arguments.workers} workers{'' if arguments.scheduler is None else ' on ' + arguments.scheduler}; "
          f"exploring at {settings.intervals_per_second:g}/s, at most {settings.max_iter} iterations, refining "
          f"{settings.refine} optima at {problem.mesh.intervals_per_second:g}/s; {os.cpu_count()} CPUs, "
          f"load average {os.getloadavg()[0]:.2f}", flush=True)
    clock = time.perf_counter()
    run = multistart(problem, starts=arguments.starts, seed=arguments.seed, workers=arguments.workers,
                     scheduler=arguments.scheduler)
    wall = time.perf_counter() - clock
    converged = [o for o in run.outcomes if o.success]
    refined = [o.refined for o in run.optima if o.refined is not None]
    figures = {
        "wall_seconds": wall,
        "starts": len(run.outcomes),
        "converged": len(converged),
        "failed": len(run.failures),
        "failure_statuses": sorted({o.status for o in run.failures}),
        "median_start_seconds": statistics.median(o.seconds for o in run.outcomes),
        "exploration_optima": len(run.exploration_optima),
        "distinct_optima": len(run.optima),
        "optima": [{"objective": o.objective, "starts": list(o.starts), "refined_iterations": o.refined.iterations,
                    "refined_seconds": o.refined.seconds} for o in run.optima],
        "best_objective": None if run.best is None else run.best.objective,
        "best_status": None if run.best is None else run.best.status,
        "load_average_after": os.getloadavg()[0],
        "target_met": wall < TARGET_SECONDS,
    }
    print(f"wall {wall:.1f} s for {len(run.outcomes)} starts (median {figures['median_start_seconds']:.1f} s per "
          f"exploring start); converged {len(converged)}, failed {len(run.failures)} {figures['failure_statuses']}")
    print(f"distinct optima: {len(run.exploration_optima)} while exploring, {len(run.optima)} after refining "
          f"{len(refined)}")
    for optimum in run.optima:
        print(f"  J = {optimum.objective:.6e} from {optimum.count} starts {list(optimum.starts)} "
              f"(refined in {optimum.refined.iterations} iterations, {optimum.refined.seconds:.1f} s)")
    if run.best is not None:
        print(f"best refined J = {run.best.objective:.6e} ({run.best.status})")
    else:
        print("no refined optimum converged")
    print(f"target (< {TARGET_SECONDS:.0f} s): {'met' if figures['target_met'] else 'NOT met'}; "
          f"load average now {figures['load_average_after']:.2f} (other work shares this machine)")
    if arguments.json:
        with open(arguments.json, "w", encoding="utf-8") as stream:
            json.dump(figures, stream, indent=1)


if __name__ == "__main__":
    main()
