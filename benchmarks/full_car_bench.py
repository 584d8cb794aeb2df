"""Benchmark: the full car's identification against the quarter car's, in one process (issue 12).

Runs, one after the other, each from a cold cache:

1. the quarter car, the article's case: ``airspring.identify(airspring.load_problem())``
   (``problems/paper.toml``: 20 s, six design parameters);
2. the full car from the problem's own start:
   ``identify_full_car(load_full_car_problem())`` (``problems/full_car.toml``:
   front and rear GENSYS springs, 12 design parameters, ``--horizon`` s);
3. the full car seeded by the quarter car's design on both axles (``--no-seed`` skips it).

Prints for each: wall time (build, march and solve as the result's timing
says, and the whole call), Ipopt iterations, objective, the NLP's size, and
for the full car the NRMSE of heave, pitch and roll per road; then the ratio
full car / quarter car of the wall times (issue 12's target: under 10).

    python benchmarks/full_car_bench.py [--horizon 4] [--no-seed] [--no-quarter]
"""

from __future__ import annotations

import argparse
import time


def _quarter_car() -> tuple[float, object]:
    import airspring
    from airspring.fit.identification import clear_cache

    clear_cache()
    tick = time.perf_counter()
    result = airspring.identify(airspring.load_problem())
    return time.perf_counter() - tick, result


def _full_car(horizon: float | None, seed: object = None) -> tuple[float, object]:
    from airspring.car.identification import identify_full_car
    from airspring.car.problem import load_full_car_problem

    problem = load_full_car_problem()
    if horizon is not None:
        problem = problem.with_options(horizon=horizon)
    tick = time.perf_counter()
    result = identify_full_car(problem, seed)
    return time.perf_counter() - tick, result


def _timing(result: object) -> str:
    return ", ".join(f"{k} {v:.1f} s" for k, v in result.timing.items())


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--horizon", type=float, default=None, help="full car's horizon (s); default the file's")
    parser.add_argument("--no-seed", action="store_true", help="skip the seeded full-car run")
    parser.add_argument("--no-quarter", action="store_true", help="skip the quarter car")
    arguments = parser.parse_args(argv)

    quarter_wall = None
    if not arguments.no_quarter:
        quarter_wall, quarter = _quarter_car()
        print(f"quarter car  ({quarter.problem.source}, {quarter.problem.horizon:g} s): {quarter.message}")
        print(f"  wall {quarter_wall:.1f} s ({_timing(quarter)}); {quarter.nit} iterations; objective "
              f"{quarter.objective:.6e}; {quarter.diagnostics['n_variables']:,} variables")
        print("  NRMSE " + ", ".join(f"{fit.name} {fit.nrmse:.4f}" for fit in quarter.roads))
        seed = quarter.design
    else:
        seed = None
    runs = [("own start", None)]
    if not arguments.no_seed:
        if seed is None:
            seed = {"initial_pressure": 633e3, "bag_diameter": 0.2, "bag_height": 0.75, "reservoir_volume": 0.0272,
                    "pipe_length": 5.0, "pipe_diameter": 0.0188}
        runs.append(("quarter-car seed", seed))
    for label, start in runs:
        wall, result = _full_car(arguments.horizon, start)
        print(f"full car, {label} ({result.problem.source}, {result.problem.horizon:g} s): {result.message}")
        print(f"  wall {wall:.1f} s ({_timing(result)}); {result.nit} iterations; objective {result.objective:.6e}; "
              f"{result.diagnostics['n_variables']:,} variables")
        for fit in result.roads:
            print(f"  {fit.name:9s} NRMSE heave {fit.nrmse['body_heave']:.4f}  pitch {fit.nrmse['body_pitch']:.4f}  "
                  f"roll {fit.nrmse['body_roll']:.4f}")
        print("  at bounds: " + (", ".join(f"{n} ({s})" for n, s in result.at_bounds.items()) or "none"))
        if quarter_wall:
            print(f"  ratio full car / quarter car wall: {wall / quarter_wall:.2f} (target < 10)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
