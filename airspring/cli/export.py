"""Command line: ``python -m airspring.export [PROBLEM.toml] [--out DIR] [--fmu [--fmu-only]]`` (``airspring export``).

Writes the models, the GENSYS coefficient map, one-road simulators and the
identification as CasADi functions with their manifest (:func:`airspring.export.export`);
for a full-car problem (``model = "full_car"``) its full-car simulators and
``full_car_identify``, with the full car's model functions in ``full_car/``.
``--fmu`` writes, in addition, the five FMI 2.0 FMUs of :func:`airspring.fmu.write_fmus`
(the GENSYS and polytropic air springs as force elements, the passive, GENSYS-air and
polytropic-air quarter cars) into the same folder; ``--fmu-only`` writes the FMUs
and nothing else (a few seconds). Their design is the ``design`` entry of
``--design result.json`` (written by ``airspring identify``), else the problem's
initial design; constants and vehicle are the problem's. The printed output says
which design was used.
Exit codes: 0 written; 2 bad input; 1 an unexpected error. Every error ends as
one line on stderr (:mod:`airspring.cli.guard`); ``--debug`` shows the traceback.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from airspring.cli.guard import Guard, default_folder, guarded, output_folder
from airspring.export.files import IDENTIFICATION_HORIZON
from airspring.pipeline import EXIT_BAD_INPUT, EXIT_SUCCESS

__all__ = ["main"]


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2, as for any bad input
        self.exit(EXIT_BAD_INPUT, f"airspring.export: error: {' '.join(message.split())}\n")


def _parser(prog: str) -> argparse.ArgumentParser:
    parser = _Parser(prog=prog, description="Write the models, the GENSYS coefficient map, one-road "
                     "simulators and the identification as CasADi functions, plus C code of the models; "
                     "for a full-car problem its full-car simulators and full_car_identify.")
    parser.add_argument("problem", nargs="?", help="problem file (TOML), quarter-car or full-car (model = \"full_car\"); default: the "
                        "article's case, problems/paper.toml")
    parser.add_argument("--out", type=Path, help="output folder (default: a new folder runs/export-<timestamp>/)")
    parser.add_argument("--identification-horizon", type=float, default=IDENTIFICATION_HORIZON, metavar="SECONDS",
                        help=f"horizon of the exported identification (default {IDENTIFICATION_HORIZON:g} s; 0: none)")
    parser.add_argument("--sample-step", type=float, metavar="SECONDS",
                        help="output step of the simulators (default: the problem's validation.sample_step)")
    parser.add_argument("--no-c", action="store_true", help="do not generate C code")
    parser.add_argument("--fmu", action="store_true", help="also write FMI 2.0 FMUs (Model Exchange and Co-Simulation) "
                        "of the air springs as force elements and of the quarter cars; needs a C compiler")
    parser.add_argument("--fmu-only", action="store_true", help="write the FMUs only, not the CasADi functions "
                        "(implies --fmu)")
    parser.add_argument("--design", type=Path, metavar="RESULT.json", help="with --fmu: the design of the FMUs, the "
                        "'design' entry of a result.json of 'airspring identify' (default: the problem's initial design)")
    parser.add_argument("--debug", action="store_true", help="on an error, show the traceback and what the libraries printed")
    return parser


def main(argv: Sequence[str] | None = None, *, prog: str = "python -m airspring.export") -> int:
    """Run the command line; returns the exit code."""
    arguments = _parser(prog).parse_args(argv)
    return guarded("airspring.export", arguments.debug, lambda guard: _main(arguments, guard))


def _main(arguments: argparse.Namespace, guard: Guard) -> int:
    import math

    from airspring.errors import ExportError
    from airspring.export.files import export, is_full_car

    for option, value in (("--identification-horizon", arguments.identification_horizon),
                          ("--sample-step", arguments.sample_step)):
        if value is not None and not math.isfinite(value):
            raise ExportError(f"{option} must be a finite number of seconds; got {value}")
    problem = _load(arguments.problem)
    horizon = arguments.identification_horizon
    if not 0 <= horizon:
        raise ExportError(f"--identification-horizon must be a number of seconds >= 0 (0: none); got {horizon:g}")
    step = arguments.sample_step
    if step is not None and not 0 < step <= problem.horizon / 2:
        raise ExportError(f"--sample-step must be within (0, {problem.horizon / 2:g}] s (half the horizon); got {step:g}")
    fmu = arguments.fmu or arguments.fmu_only
    if fmu and is_full_car(problem):
        raise ExportError(f"{problem.source} is a full-car problem: the FMUs (--fmu, --fmu-only) are the quarter "
                          "car's and its air springs'; export them from a quarter-car problem")
    if arguments.design is not None and not fmu:
        raise ExportError("--design sets the design of the FMUs: give it with --fmu or --fmu-only")
    if fmu:
        from airspring.fmu import find_c_compiler

        find_c_compiler()  # no compiler: one line naming what was looked for, exit 2, before anything is written
        design, origin = _fmu_design(arguments.design, problem)
    folder = output_folder(arguments.out or default_folder("export"), guard)
    guard.stage = "exporting"
    if not arguments.fmu_only:
        export(
            problem,
            folder,
            identification_horizon=horizon,
            sample_step=step,
            c_code=not arguments.no_c,
            printer=print,
        )
    if fmu:
        from airspring.fmu import FMI_VERSION, write_fmus

        print(f"FMUs (FMI {FMI_VERSION}, Model Exchange and Co-Simulation); design: {origin}: "
              + ", ".join(f"{n} = {v:g}" for n, v in design.items()))
        written = write_fmus(folder, design=design, constants=problem.constants,
                             passive_parameters=problem.passive_parameters,
                             models=_fmu_models(problem))
        for path in written.values():
            print(f"wrote {path} ({path.stat().st_size / 1e3:.0f} kB)")
    return EXIT_SUCCESS


def _load(path: str | None) -> Any:
    """The problem of a file: a full-car problem (``model = "full_car"``) or a quarter-car one."""
    from airspring.car.problem import is_full_car_problem, load_full_car_problem
    from airspring.errors import ProblemError
    from airspring.problem.loader import load_problem
    from airspring.problem.schema import load_toml

    if path is not None and is_full_car_problem(load_toml(Path(path), error=ProblemError)):
        return load_full_car_problem(path)
    return load_problem(path)


def _fmu_models(problem: Any) -> tuple[str, ...]:
    """The elements whose FMUs are written: the problem's, and every other built-in one of its design."""
    from airspring.physics.springs.registry import BUILT_IN, element_class

    own = problem.spring
    return (own.name, *(n for n in BUILT_IN if n != own.name and element_class(n).design_parameters == own.design_parameters))


def _fmu_design(path: Path | None, problem: Any) -> tuple[dict[str, float], str]:
    """The design of the FMUs and where it comes from: ``--design result.json``, else the problem's initial one."""
    from airspring.errors import ExportError
    from airspring.registry import quantity
    from airspring.storage import loads_strict

    names = problem.design.names
    if path is None:
        return ({n: float(problem.design.initial[n]) for n in names},
                f"the initial design of the problem {problem.source} (no --design given)")
    try:
        document = loads_strict(Path(path).read_text(encoding="utf-8"))
    except ValueError as error:  # json.JSONDecodeError and the strict reader's refusals
        raise ExportError(f"--design {path}: not a result.json of 'airspring identify' ({error})") from None
    entry = document.get("design") if isinstance(document, dict) else None
    if not isinstance(entry, dict):
        raise ExportError(f"--design {path}: no 'design' entry (a mapping of the six design parameters); "
                          "give a result.json written by 'airspring identify'")
    if document.get("success") is not True:
        raise ExportError(f"--design {path}: the identification did not succeed (success = {document.get('success')}, "
                          f"status {document.get('status')!r}: {document.get('message')}); its design is not an "
                          "identified design")
    missing = [n for n in names if n not in entry]
    unknown = sorted(set(entry) - set(names))
    if missing or unknown:
        raise ExportError(f"--design {path}: key 'design' must hold exactly {', '.join(names)}"
                          + (f"; missing {', '.join(missing)}" if missing else "")
                          + (f"; unknown {', '.join(unknown)}" if unknown else ""))
    design = {}
    for name in names:
        value, allowed = entry[name], quantity(name)
        low = "(" if allowed.exclusive_minimum else "["
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not allowed.allows(float(value)):
            raise ExportError(f"--design {path}: key 'design.{name}' must be a number in {low}{allowed.minimum:g}, "
                              f"{allowed.maximum:g}] {allowed.unit}; got {value!r}")
        design[name] = float(value)
    return design, f"the identified design of {path}"


if __name__ == "__main__":
    sys.exit(main())
