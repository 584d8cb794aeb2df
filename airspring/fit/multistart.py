"""Multistart: many starting designs, every status checked, local optima clustered.

One start proves nothing: the article's problem has several local optima
(model.md section 7). :func:`multistart` runs the problem's own guess plus
``starts`` designs from a seeded Latin hypercube in the (scaled) box, each on an
exploration mesh (the problem's coarse mesh, first smoothing width: cheap), on a
local process pool, a Dask cluster, or in this process. Every Ipopt status is
kept: a failed start is counted and reported, never taken as an optimum.
Successful starts are clustered by objective and by their four response
coefficients -- not by the design itself, which the response does not determine
(six parameters act through four coefficients, so one optimum is a whole family
of designs; the spread of designs within a cluster is reported instead). The
best start of each of the best clusters is then refined by the full
identification (final mesh, every smoothing width), and the best refined
optimum is the answer.

What is fitted is a problem's *kind* (:func:`airspring.fit.kinds.fit_kind`): a small object
that says how a start is drawn from the box, solved, and described (the quarter car's
:class:`~airspring.fit.kinds.QuarterCarFit`, the full car's
:class:`airspring.car.multistart.FullCarFit`), so both cars
share this one engine: the same exploration, accounting, clustering, refinement,
files and resume.

Every finished start is written to ``<folder>/starts/start_NNN.json`` as it
finishes, so an interrupted run keeps them and ``resume`` skips them. When the
run starts, its settings (starts, seed, refine, the problem file and the
fingerprint) are written to ``<folder>/starts/settings.json``, so that a resume
needs nothing but the folder (:func:`read_settings`). A finished start is never
overwritten: a run refuses a folder that holds starts of another run, and
resuming one only runs the starts that are missing. The fingerprint
(:func:`fingerprint`) hashes the problem's content, not the path it was read
from, so a run started from one folder resumes from another. Every file is
strict JSON (:func:`airspring.storage.dumps_strict`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import signal
import time
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from airspring.errors import AirspringError
from airspring.fit.identification import IdentificationResult
from airspring.fit.kinds import fit_kind
from airspring.fit.workers import check_scheduler, run_tasks
from airspring.problem.problem import Problem
from airspring.storage import NOTE_SUFFIX, dumps_strict, loads_strict, remove_stale_temporaries, write_atomic

__all__ = [
    "latin_hypercube",
    "start_designs",
    "exploration_problem",
    "run_start",
    "StartOutcome",
    "Optimum",
    "MultistartResult",
    "multistart",
    "cluster",
    "fingerprint",
    "read_settings",
    "check_resume",
    "check_scheduler",
    "SETTINGS_NAME",
    "STARTS_FOLDER",
]

STARTS_FOLDER = "starts"
#: The settings of a multistart, in ``<folder>/starts/``, written when it starts.
SETTINGS_NAME = "settings.json"
_FORMAT = "airspring-multistart"


def latin_hypercube(count: int, dimension: int, seed: int) -> np.ndarray:
    """``count`` points in ``[0, 1]^dimension``, one in each of ``count`` strata per axis."""
    rng = np.random.default_rng(seed)
    strata = np.array([rng.permutation(count) for _ in range(dimension)]).T
    return (strata + rng.random((count, dimension))) / count


def start_designs(problem: Problem, starts: int, seed: int) -> list[dict[str, float]]:
    """The problem's own guess first, then ``starts`` Latin-hypercube designs in its box."""
    if not (isinstance(starts, int) and starts >= 0):
        raise AirspringError(f"starts must be a whole number >= 0; got {starts!r}")
    kind = fit_kind(problem)
    designs = [kind.initial(problem)]
    for point in latin_hypercube(starts, kind.dimension(problem), seed):
        designs.append(kind.from_unit(problem, point))
    return designs


def exploration_problem(problem: Problem) -> Problem:
    """The problem as each start explores it: its first ``multistart.horizon`` seconds,
    on the exploration mesh, at the first smoothing width, iterations capped.

    Exploring is only to find basins; every optimum kept is refined on the full
    problem, and only refined results are reported as optima."""
    settings = problem.multistart
    mesh = {"intervals_per_second": settings.intervals_per_second, "coarse_intervals_per_second": 0.0}
    solver = {"max_iter": settings.max_iter, "exact_retry": settings.exact_retry and problem.solver.exact_retry}
    horizon = settings.horizon
    horizon = problem.horizon if horizon <= 0 else min(horizon, problem.horizon)
    return problem.with_options(mesh=mesh, eps_schedule=tuple(problem.eps_schedule[:1]), solver=solver, horizon=horizon)


@dataclass(frozen=True)
class StartOutcome:
    """What one start reached (JSON-serialisable)."""

    index: int
    initial_design: dict[str, float]
    success: bool
    status: str
    message: str
    objective: float | None = None
    design: dict[str, float] | None = None
    coefficients: dict[str, float] | None = None
    nrmse: dict[str, float] | None = None
    iterations: int = 0
    seconds: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> StartOutcome:
        """From :meth:`to_dict`'s content (notes beside null numbers are dropped); TypeError if it is not one."""
        if not isinstance(data, dict):
            raise TypeError(f"a start outcome must be a JSON object; got {type(data).__name__}")
        names = {item.name for item in dataclasses.fields(cls)}
        missing = [name for name in ("index", "initial_design", "success", "status", "message") if name not in data]
        if missing:
            raise TypeError(f"missing {', '.join(missing)}")
        if not isinstance(data["index"], int) or isinstance(data["index"], bool) or data["index"] < 0:
            raise TypeError(f"index must be a whole number >= 0; got {data['index']!r}")
        if not isinstance(data["success"], bool):
            raise TypeError(f"success must be true or false; got {data['success']!r}")
        data = _without_notes(data)
        outcome = cls(**{k: v for k, v in data.items() if k in names})
        if outcome.success and not (isinstance(outcome.objective, (int, float)) and isinstance(outcome.coefficients, dict)
                                    and isinstance(outcome.design, dict)):
            raise TypeError("a successful start needs its objective, design and coefficients")
        return outcome


def _without_notes(value: Any) -> Any:
    """``value`` without the notes :func:`airspring.storage.dumps_strict` puts beside null numbers."""
    if isinstance(value, dict):
        return {k: _without_notes(v) for k, v in value.items()
                if not (isinstance(k, str) and k.endswith(NOTE_SUFFIX) and k[: -len(NOTE_SUFFIX)] in value)}
    if isinstance(value, list):
        return [_without_notes(v) for v in value]
    return value


def _outcome(index: int, design: dict[str, float], result: IdentificationResult, seconds: float) -> StartOutcome:
    kind = fit_kind(result.problem)
    return StartOutcome(
        index=index,
        initial_design=design,
        success=bool(result.success),
        status=result.status,
        message=result.message,
        objective=float(result.objective),
        design=kind.design(result),
        coefficients=kind.coefficients(result),
        nrmse=kind.nrmse(result),
        iterations=result.nit,
        seconds=seconds,
    )


def run_start(problem: Problem, index: int, design: dict[str, float]) -> StartOutcome:
    """Solve ``problem`` from ``design``; any exception becomes a failed outcome, not a crash."""
    clock = time.perf_counter()
    try:
        result = fit_kind(problem).solve(problem, design)
    except Exception as error:  # a start that crashes is a failed start, reported as such
        return StartOutcome(index, design, False, f"error: {type(error).__name__}", str(error), seconds=time.perf_counter() - clock)
    return _outcome(index, design, result, time.perf_counter() - clock)


@dataclass(frozen=True)
class Optimum:
    """A cluster of starts that reached the same local optimum."""

    objective: float
    coefficients: dict[str, float]
    design: dict[str, float]
    starts: tuple[int, ...]
    design_spread: float  # largest distance between the cluster's designs, scaled box units
    refined: StartOutcome | None = None

    @property
    def count(self) -> int:
        return len(self.starts)


def _same(first: StartOutcome, second: StartOutcome, objective_rtol: float, coefficient_rtol: float) -> bool:
    """Same local optimum: objectives and the logs of the invariants the response sees agree
    (:meth:`~airspring.physics.springs.base.AirSpring.invariants`: GENSYS's four coefficients)."""
    logs = np.log([first.coefficients[n] for n in first.coefficients])
    reference = np.log([second.coefficients[n] for n in first.coefficients])
    close = abs(first.objective - second.objective) <= objective_rtol * max(abs(second.objective), 1e-300)
    return close and float(np.max(np.abs(logs - reference))) <= coefficient_rtol


def _spread(problem: Problem, designs: list[dict[str, float]]) -> float:
    """Largest distance between designs in the scaled box."""
    kind = fit_kind(problem)
    points = np.array([kind.to_unit(problem, d) for d in designs])
    return float(np.max(np.linalg.norm(points[:, None, :] - points[None, :, :], axis=2)))


def _groups(items: list[Any], outcome_of: Callable[[Any], StartOutcome], objective_rtol: float, coefficient_rtol: float) -> list[list[Any]]:
    groups: list[list[Any]] = []
    for item in sorted(items, key=lambda i: outcome_of(i).objective):
        for group in groups:
            if _same(outcome_of(item), outcome_of(group[0]), objective_rtol, coefficient_rtol):
                group.append(item)
                break
        else:
            groups.append([item])
    return groups


def cluster(
    outcomes: Iterable[StartOutcome], problem: Problem, *, objective_rtol: float = 1e-4, coefficient_rtol: float = 1e-2
) -> list[Optimum]:
    """Group successful starts whose objectives and log-coefficients agree; best first."""
    successful = [o for o in outcomes if o.success]
    optima = []
    for group in _groups(successful, lambda o: o, objective_rtol, coefficient_rtol):
        head = group[0]
        spread = _spread(problem, [o.design for o in group])
        optima.append(Optimum(head.objective, head.coefficients, head.design, tuple(o.index for o in group), spread))
    return optima


def _merge_refined(
    explored: list[Optimum], problem: Problem, objective_rtol: float = 1e-4, coefficient_rtol: float = 1e-2
) -> list[Optimum]:
    """Distinct optima of the full problem: the refined results clustered again, each
    counting every exploring start that led to it (several coarse optima may refine
    to one)."""
    refined = [o for o in explored if o.refined is not None and o.refined.success]
    merged = []
    for group in _groups(refined, lambda o: o.refined, objective_rtol, coefficient_rtol):
        head = group[0].refined
        starts = tuple(sorted(i for o in group for i in o.starts))
        spread = _spread(problem, [o.refined.design for o in group])
        merged.append(Optimum(head.objective, head.coefficients, head.design, starts, spread, head))
    return merged


@dataclass(frozen=True, eq=False)
class MultistartResult:
    """All starts, the distinct optima (best first), and the refined best result.

    ``optima`` are the distinct optima of the full problem (refined results,
    clustered); ``exploration_optima`` the clusters of the exploring starts.
    """

    outcomes: tuple[StartOutcome, ...]
    optima: tuple[Optimum, ...]
    exploration_optima: tuple[Optimum, ...]
    best: IdentificationResult | None
    interrupted: bool
    seconds: float
    settings: dict[str, Any] = field(default_factory=dict)

    @property
    def failures(self) -> tuple[StartOutcome, ...]:
        return tuple(o for o in self.outcomes if not o.success)

    def to_dict(self) -> dict[str, Any]:
        return {
            "settings": self.settings,
            "interrupted": self.interrupted,
            "seconds": self.seconds,
            "starts": len(self.outcomes),
            "failures": [{"index": o.index, "status": o.status, "message": o.message} for o in self.failures],
            "optima": [
                {
                    "objective": o.objective,
                    "coefficients": o.coefficients,
                    "design": o.design,
                    "count": o.count,
                    "starts": list(o.starts),
                    "design_spread": o.design_spread,
                    "refined": None if o.refined is None else o.refined.to_dict(),
                }
                for o in self.optima
            ],
            "best": None
            if self.best is None
            else {"success": self.best.success, "objective": self.best.objective, "design": self.best.design},
            "outcomes": [o.to_dict() for o in self.outcomes],
        }


#: Problem fields that do not change what a start computes (messages, the integrator's check, resources).
_NOT_IN_FINGERPRINT = ("source", "title", "checks", "validation", "limits")


def _canonical(value: Any, top: bool = False) -> Any:
    """``value`` as plain JSON values that say what it is, not where it came from: dataclass
    fields (private ones, ``source`` and ``name`` of data aside), arrays by their SHA-256."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        skip = _NOT_IN_FINGERPRINT if top else ("source",)
        fields = {item.name: _canonical(getattr(value, item.name)) for item in dataclasses.fields(value)
                  if not item.name.startswith("_") and item.name not in skip}
        return {"__type__": type(value).__name__, **fields}
    if isinstance(value, np.ndarray):
        array = np.ascontiguousarray(np.asarray(value, dtype=float))
        return {"__array__": list(array.shape), "sha256": hashlib.sha256(array.tobytes()).hexdigest()}
    if isinstance(value, dict) or hasattr(value, "items"):
        return {str(k): _canonical(v) for k, v in sorted(value.items(), key=lambda item: str(item[0]))}
    if isinstance(value, (list, tuple)):
        return [_canonical(v) for v in value]
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (np.floating, np.integer)):
        return repr(value.item())
    if value is None or isinstance(value, (bool, int, str)):
        return value
    return repr(value)


def fingerprint(problem: Problem, designs: list[dict[str, float]]) -> str:
    """A hash of what a start depends on, so ``resume`` only reuses matching starts.

    It hashes the problem's content (vehicle, constants, box, roads and their
    data, horizon, mesh, smoothing, solver, multistart settings) and the start
    designs, not the file it was read from: the same problem read through
    another path, or from another working folder, has the same fingerprint."""
    text = json.dumps({"problem": _canonical(problem, top=True), "designs": _canonical(designs)}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _read_json(path: Path, what: str) -> Any:
    try:
        return loads_strict(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, ValueError) as error:
        raise AirspringError(f"{path}: {what} is not valid (strict) JSON ({error}); delete it to run that part again, "
                             "or resume into another --out") from None
    except OSError as error:
        raise AirspringError(f"{path}: cannot read {what} ({error.strerror or error})") from None


def read_settings(folder: Path) -> dict[str, Any] | None:
    """The settings of the multistart kept in ``folder``: ``starts/settings.json`` (written when it
    started), else the ``settings`` of ``multistart.json`` (written when it ended); None if neither."""
    folder = Path(folder)
    for path, pick in ((folder / STARTS_FOLDER / SETTINGS_NAME, lambda d: d),
                       (folder / "multistart.json", lambda d: d.get("settings") if isinstance(d, dict) else None)):
        if path.is_file():
            settings = pick(_read_json(path, "the multistart's settings"))
            if not isinstance(settings, dict):
                raise AirspringError(f"{path}: not the settings of an airspring multistart")
            for key in ("starts", "seed"):
                value = settings.get(key)
                if not isinstance(value, int) or isinstance(value, bool) or value < 0:
                    raise AirspringError(f"{path}: {key} must be a whole number >= 0; got {value!r}")
            return settings
    return None


def _read_starts(folder: Path) -> list[tuple[Path, str | None, StartOutcome]]:
    """Every start file in ``folder/starts``: (path, fingerprint, outcome); a corrupt one is an error."""
    found = []
    for path in sorted((Path(folder) / STARTS_FOLDER).glob("start_*.json")):
        data = _read_json(path, "a finished start")
        try:
            if not isinstance(data, dict) or "outcome" not in data:
                raise TypeError("no 'outcome'")
            outcome = StartOutcome.from_dict(data["outcome"])
        except TypeError as error:
            raise AirspringError(f"{path}: not a finished start of airspring ({error}); delete it to run that start "
                                 "again") from None
        found.append((path, data.get("fingerprint"), outcome))
    return found


def _same_folder(first: Path | None, second: Path | None) -> bool:
    if first is None or second is None:
        return False
    try:
        return Path(first).resolve() == Path(second).resolve()
    except OSError:
        return False


def check_resume(problem: Problem, resume: Path, starts: int, seed: int) -> None:
    """Refuse to resume ``resume`` with a problem or starts other than the ones its starts were run with."""
    stored = read_settings(resume)
    key = fingerprint(exploration_problem(problem), start_designs(problem, starts, seed))
    if stored is not None and stored.get("fingerprint") not in (None, key):
        where = stored.get("problem_file") or "the built-in problem (problems/paper.toml)"
        raise AirspringError(
            f"--resume {resume}: its starts were run with another problem or other settings (fingerprint "
            f"{stored.get('fingerprint')}, problem {where}); this problem ({problem.source}) has {key}: give the "
            "problem file it was started with"
        )
    others = sorted({found for _, found, _ in _read_starts(resume) if found != key})
    if others:
        raise AirspringError(
            f"--resume {resume}: {STARTS_FOLDER}/ holds starts of another problem or other settings (fingerprint "
            f"{', '.join(map(str, others))}; this run's is {key}); give the problem file and --starts/--seed it was "
            "started with"
        )


def _save(folder: Path | None, key: str, outcome: StartOutcome) -> None:
    if folder is None:
        return
    (folder / STARTS_FOLDER).mkdir(parents=True, exist_ok=True)
    text = dumps_strict({"fingerprint": key, "outcome": outcome.to_dict()})
    write_atomic(folder / STARTS_FOLDER / f"start_{outcome.index:03d}.json", text)


class _Terminate(Exception):
    """Raised when Ctrl-C or SIGTERM asked the run to stop."""


def multistart(
    problem: Problem,
    *,
    starts: int,
    seed: int = 0,
    workers: int = 1,
    scheduler: str | None = None,
    folder: Path | None = None,
    resume: Path | None = None,
    refine: int | None = None,
    progress: Callable[[int, int, float | None, int], None] | None = None,
    runner: Callable[[Problem, int, dict[str, float]], StartOutcome] = run_start,
    problem_file: str | None = None,
) -> MultistartResult:
    """Run ``starts`` Latin-hypercube starts plus the problem's guess, cluster, refine.

    Parameters
    ----------
    starts, seed : int
        Number of Latin-hypercube starts and their seed.
    workers : int
        Processes of the local pool (1: run in this process).
    scheduler : str, optional
        A Dask scheduler address, or ``"local"`` for a local Dask cluster of
        ``workers`` processes (needs the ``airspring[distributed]`` extra).
    folder : Path, optional
        Where every finished start is written (``starts/start_NNN.json``).
    resume : Path, optional
        A folder of an earlier run of the same problem and starts: its finished
        starts are read and skipped (starts of another fingerprint are not
        reused; in ``folder`` itself they are an error, never overwritten).
    refine : int, optional
        How many of the best distinct optima to refine on the final mesh
        (default: the problem's ``multistart.refine``).
    progress : callable, optional
        Called after each start with (done, total, best objective, failures).
    runner : callable
        Solves one start (for tests: a runner that fails on purpose).
    problem_file : str, optional
        The problem file, recorded in the settings so that a resume can find it
        (absolute path; None: the built-in problem).
    """
    if not (isinstance(workers, int) and workers >= 1):
        raise AirspringError(f"workers must be a whole number >= 1; got {workers!r}")
    clock = time.perf_counter()
    refine = problem.multistart.refine if refine is None else refine
    designs = start_designs(problem, starts, seed)
    explore = exploration_problem(problem)
    key = fingerprint(explore, designs)
    finished: dict[int, StartOutcome] = {}
    if resume is not None:
        if not Path(resume).is_dir():
            raise AirspringError(f"--resume {resume}: no such folder")
        finished = {o.index: o for _, found, o in _read_starts(Path(resume)) if found == key and o.index < len(designs)}
    settings = {"format": _FORMAT, "starts": starts, "seed": seed, "refine": refine, "fingerprint": key,
                "problem_file": problem_file, "exploration_intervals_per_second": explore.mesh.intervals_per_second}
    if folder is not None:
        folder = Path(folder)
        remove_stale_temporaries(folder / STARTS_FOLDER, ["start_*.json", SETTINGS_NAME])
        remove_stale_temporaries(folder, ["multistart.json"])
        present = _read_starts(folder)
        if _same_folder(folder, resume):
            others = [path.name for path, found, _ in present if found != key]
            if others:
                raise AirspringError(f"{folder / STARTS_FOLDER} holds starts of another problem or other settings "
                                     f"({', '.join(others[:3])}{', ...' if len(others) > 3 else ''}); they are not "
                                     "overwritten: resume with the problem and --starts/--seed they were run with")
        elif present:
            raise AirspringError(f"{folder / STARTS_FOLDER} already holds {len(present)} finished start(s) of a "
                                 f"multistart; they are not overwritten: --resume {folder} continues that run, or choose "
                                 "another --out")
        (folder / STARTS_FOLDER).mkdir(parents=True, exist_ok=True)
        write_atomic(folder / STARTS_FOLDER / SETTINGS_NAME, dumps_strict(settings))
        for outcome in finished.values():
            if not (folder / STARTS_FOLDER / f"start_{outcome.index:03d}.json").exists():
                _save(folder, key, outcome)
    pending = [i for i in range(len(designs)) if i not in finished]

    stop = {"requested": False}

    def report(outcome: StartOutcome) -> None:
        if stop["requested"]:  # an outcome cut short by the interrupt is not a failed start
            raise _Terminate()
        finished[outcome.index] = outcome
        _save(folder, key, outcome)
        if progress is not None:
            good = [o.objective for o in finished.values() if o.success]
            progress(len(finished), len(designs), min(good) if good else None, sum(not o.success for o in finished.values()))

    interrupted = False

    def on_signal(signum: int, frame: Any) -> None:
        # Remember the request: inside Ipopt, CasADi turns the exception into a
        # stopped solve and returns, and the outcome that comes back must then be
        # dropped, not saved as a failure (so that resume runs it again).
        stop["requested"] = True
        raise KeyboardInterrupt

    previous = {}
    for number in (signal.SIGINT, signal.SIGTERM):
        try:
            previous[number] = signal.signal(number, on_signal)
        except ValueError:  # not the main thread: leave the signals alone
            break
    outcomes: tuple[StartOutcome, ...] = ()
    optima: list[Optimum] = []
    best = None
    try:
        run_tasks([(runner, (explore, i, designs[i])) for i in pending], workers, scheduler, report)
        outcomes = tuple(finished[i] for i in sorted(finished))
        optima = cluster(outcomes, problem)
        refined: dict[int, IdentificationResult] = {}
        tasks = [(_refine, (problem, k, optimum.design)) for k, optimum in enumerate(optima[:refine])]
        run_tasks(tasks, workers, scheduler, lambda item: item[1] is not None and refined.__setitem__(item[0], item[1]))
        for k, result in refined.items():
            optima[k] = _replace_refined(optima[k], _outcome(-1, optima[k].design, result, sum(result.timing.values())))
        converged = [r for r in refined.values() if r.success]
        best = min(converged, key=lambda r: r.objective) if converged else None
        final_optima = _merge_refined(optima[:refine], problem)
    except (KeyboardInterrupt, _Terminate):
        interrupted = True
        outcomes = tuple(finished[i] for i in sorted(finished))
        optima = cluster(outcomes, problem)
        final_optima = []
    finally:
        for number, handler in previous.items():
            signal.signal(number, handler)
    settings = {**settings, "workers": workers, "scheduler": scheduler}
    return MultistartResult(outcomes, tuple(final_optima), tuple(optima), best, interrupted, time.perf_counter() - clock, settings)


def _refine(problem: Problem, position: int, design: dict[str, float]) -> tuple[int, IdentificationResult | None]:
    """The full identification from an optimum's design; None if it raised (an optimum not refined, not a crash)."""
    try:
        return position, fit_kind(problem).solve(problem, design)
    except AirspringError:
        return position, None


def _replace_refined(optimum: Optimum, refined: StartOutcome) -> Optimum:
    return Optimum(optimum.objective, optimum.coefficients, optimum.design, optimum.starts, optimum.design_spread, refined)
