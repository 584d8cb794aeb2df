"""Named-I/O CasADi functions to files and back (``airspring export`` writes them).

:func:`export` writes, for a problem, one serialized ``.casadi`` file per
function (models, GENSYS coefficient map, one-road simulators, the
identification), C code of the model functions (``airspring_models.c`` and
``.h``) and ``manifest.json``, which lists every function with its file,
SHA-256, the CasADi version that wrote it, and the name, shape, unit and
meaning of every input and output. The full car's model functions
(:mod:`airspring.export.full_car`) are always written as the group
``full_car/``: a subfolder with its own ``manifest.json`` (the same format, so
:func:`load_export` reads it) and C code ``airspring_full_car.c``; the top
manifest lists it under ``groups``. For a full-car problem
(``model = "full_car"``) the top level holds its full-car simulators and its
identification ``full_car_identify`` instead of the quarter car's functions,
and ``full_car/`` the model functions of its elements. The files need only ``casadi`` (and the
CasADi version that wrote them) to load; :func:`load_function` is the
package's checked loader. The functions themselves are built by
:mod:`airspring.export.functions`; docs/export.md lists them with their signatures.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable, Mapping
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np

from airspring import __version__
from airspring.errors import ExportError
from airspring.export.full_car import full_car_functions
from airspring.export.full_car_identification import full_car_identification
from airspring.export.full_car_simulators import full_car_simulators
from airspring.export.functions import coefficient_map, generate_c, identification, model_functions
from airspring.export.functions import simulators as sims
from airspring.numerics import sample_grid
from airspring.problem.loader import load_problem
from airspring.problem.problem import Problem
from airspring.storage import write_atomic

if TYPE_CHECKING:
    from airspring.car.problem import FullCarProblem

__all__ = [
    "ExportError",
    "export",
    "load_function",
    "load_export",
    "read_manifest",
    "MANIFEST_NAME",
    "C_BASENAME",
    "FULL_CAR_GROUP",
    "is_full_car",
]

MANIFEST_NAME = "manifest.json"
C_BASENAME = "airspring_models"
FORMAT, FORMAT_VERSION = "airspring-export", 1
#: Default horizon (s) of the exported identification: its file grows by about
#: 5 MB per road and second of horizon (CasADi serializes Ipopt's derivative
#: functions), so the default is short; the problem's own horizon when shorter.
IDENTIFICATION_HORIZON = 2.0
#: The full car's model functions go into this subfolder, with their own manifest and C code.
FULL_CAR_GROUP = "full_car"
FULL_CAR_C_BASENAME = "airspring_full_car"


# -- writing -----------------------------------------------------------------


def _io_records(function: ca.Function, meta: Mapping[str, dict], *, inputs: bool) -> list[dict]:
    names = function.name_in() if inputs else function.name_out()
    records = []
    for i, name in enumerate(names):
        sparsity = function.sparsity_in(i) if inputs else function.sparsity_out(i)
        described = {k: v for k, v in meta[name].items() if k != "name"}
        record = {"name": name, "shape": [sparsity.size1(), sparsity.size2()], **described}
        if inputs:
            default = float(function.default_in(i))
            record["default"] = None if np.isnan(default) else default
        records.append(record)
    return records


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _save(function: ca.Function, path: Path) -> None:
    partial = path.with_name(path.name + ".partial")
    function.save(str(partial))
    os.replace(partial, path)


def export(
    problem: Problem | FullCarProblem | None,
    out: str | os.PathLike[str],
    *,
    identification_horizon: float = IDENTIFICATION_HORIZON,
    simulators: bool = True,
    sample_step: float | None = None,
    c_code: bool = True,
    printer: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Write every exported function of ``problem`` into ``out``; returns the manifest.

    Parameters
    ----------
    problem : airspring.problem.problem.Problem, airspring.car.problem.FullCarProblem or None
        None: the article's case (``problems/paper.toml``). A full-car problem exports its
        full-car simulators and ``full_car_identify`` (:mod:`airspring.export.full_car_simulators`,
        :mod:`airspring.export.full_car_identification`) instead of the quarter car's functions.
    out : path
        Folder, created if needed; files of the same names are replaced and
        ``manifest.json`` is written last.
    identification_horizon : float
        Horizon (s) of the exported identification (at most the problem's);
        0 exports none.
    simulators : bool
        Whether to export the one-road simulators (a full car's: ``full_car_<car>_simulate_<road>``).
    sample_step : float, optional
        Step (s) of the simulators' output grid; default the problem's
        ``validation.sample_step``, the grid the package validates on. Their
        files grow by about 0.5 MB per 1000 grid points.
    c_code : bool
        Whether to generate C code of the model functions (CasADi generates none for the
        simulators' CVODES integrators nor for Ipopt).
    printer : callable, optional
        Receives one line per file written.

    The full car's model functions are written too, into ``out/full_car/``
    with their own manifest (module notes); the returned manifest's
    ``groups["full_car"]`` names it and its functions.
    """

    if problem is None:
        problem = load_problem(None)
    if not (np.isfinite(identification_horizon) and identification_horizon >= 0):
        raise ExportError(f"identification_horizon must be a finite number >= 0 s; got {identification_horizon}")
    if sample_step is not None and not (np.isfinite(sample_step) and 0 < sample_step <= problem.horizon / 2):
        raise ExportError(f"sample_step must be within (0, {problem.horizon / 2:g}] s (half the horizon); got {sample_step}")
    folder = Path(out)
    if folder.exists() and not folder.is_dir():
        raise ExportError(f"output {folder} exists and is not a folder")
    folder.mkdir(parents=True, exist_ok=True)
    for stale in folder.glob("*.partial"):  # left by an export that was killed while writing
        stale.unlink(missing_ok=True)
    (folder / MANIFEST_NAME).unlink(missing_ok=True)
    say = printer or (lambda line: None)

    full_car = is_full_car(problem)
    grid = sample_grid(problem.horizon, float(problem.validation.sample_step if sample_step is None else sample_step))
    if full_car:  # the problem's simulators and identification here, its model functions in full_car/
        exported = full_car_simulators(problem, grid) if simulators else []
        if identification_horizon > 0:
            exported.append(full_car_identification(problem, identification_horizon))
    else:
        exported = model_functions(problem.spring, eps=float(problem.eps_schedule[-1]))
        coefficients = coefficient_map(problem.spring)
        if coefficients is not None:
            exported.append(coefficients)
        if simulators:
            exported += sims(problem, grid)
        if identification_horizon > 0:
            exported.append(identification(problem, identification_horizon))
    functions, c_record = _write_functions(folder, exported, c_code, C_BASENAME, say)
    manifest: dict[str, Any] = {
        **_header(),
        "problem": {"source": problem.source, "title": problem.title, "model": "full_car" if full_car else "quarter_car",
                    "horizon": problem.horizon, "roads": [c.name for c in problem.roads],
                    "checks": [r.name for r in problem.checks]},
        "functions": functions,
    }
    if c_record:
        manifest["c_code"] = c_record
    manifest["groups"] = {
        FULL_CAR_GROUP: _write_full_car_group(folder / FULL_CAR_GROUP, problem, c_code, say),
    }
    write_atomic(folder / MANIFEST_NAME, json.dumps(manifest, indent=1, allow_nan=False) + "\n")
    say(f"wrote {folder / MANIFEST_NAME} ({len(functions)} functions, CasADi {ca.__version__})")
    return manifest


def _header() -> dict[str, Any]:
    return {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "airspring_version": __version__,
        "casadi_version": ca.__version__,
        "created": datetime.now(UTC).isoformat(timespec="seconds"),
    }


def _write_functions(
    folder: Path, exported: list, c_code: bool, basename: str, say: Callable[[str], None]
) -> tuple[dict[str, Any], dict[str, Any] | None]:
    """Save each exported function (and C code of those that have it) in ``folder``; their manifest records."""
    functions = {}
    for item in exported:
        path = folder / f"{item.name}.casadi"
        _save(item.function, path)
        functions[item.name] = {
            "file": path.name,
            "sha256": _sha256(path),
            "bytes": path.stat().st_size,
            "casadi_version": ca.__version__,
            "kind": item.kind,
            "description": item.description,
            "inputs": _io_records(item.function, item.inputs, inputs=True),
            "outputs": _io_records(item.function, item.outputs, inputs=False),
            "settings": item.settings,
            "c_code": f"{basename}.c" if (c_code and item.c_code) else None,
        }
        say(f"wrote {path} ({path.stat().st_size / 1e6:.2f} MB)")
    if not c_code or not any(item.c_code for item in exported):  # a full-car problem's simulators have none
        return functions, None

    names = [item.name for item in exported if item.c_code]
    source, header = generate_c([item.function for item in exported if item.c_code], folder, basename)
    record = {
        "source": source.name,
        "header": header.name,
        "sha256": _sha256(source),
        "functions": names,
        "casadi_real": "double",
        "casadi_int": "long long int",
        "build": f"cc -shared -fPIC -O2 {source.name} -o lib{basename}.so -lm",
        "api": "int NAME(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem); "
        "NAME_work(&n_arg, &n_res, &n_iw, &n_w) gives the sizes",
    }
    say(f"wrote {source} and {header.name}")
    return functions, record


def _write_full_car_group(
    group: Path, problem: Problem, c_code: bool, say: Callable[[str], None]
) -> dict[str, Any]:
    """The ``full_car/`` group: its own folder and manifest (loadable with :func:`load_export`)."""

    if group.exists() and not group.is_dir():
        raise ExportError(f"output {group} exists and is not a folder")
    group.mkdir(exist_ok=True)
    for stale in group.glob("*.partial"):
        stale.unlink(missing_ok=True)
    (group / MANIFEST_NAME).unlink(missing_ok=True)
    # a full-car problem's own body kinematics (its simulators' and identification's); a quarter car's: small angles
    kinematics = problem.kinematics if is_full_car(problem) else "small_angle"
    exported = full_car_functions(problem.constants, eps=float(problem.eps_schedule[-1]), springs=_spring_names(problem),
                                  kinematics=kinematics)
    functions, c_record = _write_functions(group, exported, c_code, FULL_CAR_C_BASENAME, say)
    manifest: dict[str, Any] = {
        **_header(),
        "group": FULL_CAR_GROUP,
        "description": "The full car of model.md section 9 (seven degrees of freedom): right-hand side, "
        "outputs and jump map, passive and with each exported air spring on every corner",
        "functions": functions,
    }
    if c_record:
        manifest["c_code"] = c_record
    write_atomic(group / MANIFEST_NAME, json.dumps(manifest, indent=1, allow_nan=False) + "\n")
    say(f"wrote {group / MANIFEST_NAME} ({len(functions)} functions)")
    return {
        "folder": group.name,
        "manifest": f"{group.name}/{MANIFEST_NAME}",
        "sha256": _sha256(group / MANIFEST_NAME),
        "functions": list(functions),
    }


def is_full_car(problem: Any) -> bool:
    """Whether ``problem`` is a full-car problem (:class:`~airspring.car.problem.FullCarProblem`)."""
    from airspring.car.problem import FullCarProblem

    return isinstance(problem, FullCarProblem)


def _spring_names(problem: Any) -> tuple[str, ...]:
    """The air-spring elements of a problem: the quarter car's one, a full car's on its air axles."""
    if is_full_car(problem):
        return tuple(dict.fromkeys(problem.springs[p].name for p in problem.air_axles))
    return (problem.spring.name,)


# -- reading -----------------------------------------------------------------


def read_manifest(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read ``manifest.json`` (or the one in a folder) with clear errors."""
    file = Path(path)
    if file.is_dir():
        file = file / MANIFEST_NAME
    if not file.is_file():
        raise ExportError(f"no manifest {file}: export the functions first (python -m airspring.export)")
    try:
        manifest = json.loads(file.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as error:
        raise ExportError(f"manifest {file} is not valid JSON: {error}") from error
    if not isinstance(manifest, dict) or manifest.get("format") != FORMAT or not isinstance(manifest.get("functions"), dict):
        raise ExportError(f"{file} is not an airspring export manifest (format {FORMAT!r} with a 'functions' table)")
    manifest["_path"] = str(file)
    return manifest


def _entry(manifest: Mapping[str, Any], path: Path) -> tuple[str, dict]:
    for name, entry in manifest["functions"].items():
        if entry.get("file") == path.name:
            return name, entry
    listed = ", ".join(e.get("file", "?") for e in manifest["functions"].values())
    raise ExportError(f"{path.name} is not listed in {manifest.get('_path', 'the manifest')}; listed: {listed}")


def load_function(
    path: str | os.PathLike[str], *, manifest: str | os.PathLike[str] | Mapping[str, Any] | None = None
) -> ca.Function:
    """Load an exported ``.casadi`` file, checked against its manifest.

    Parameters
    ----------
    path : path
        The ``.casadi`` file.
    manifest : path, mapping or None
        The manifest (file, folder or the dict :func:`read_manifest` returns);
        None uses ``manifest.json`` beside the file when there is one, else
        loads unchecked (CasADi's own errors still become :class:`ExportError`).

    Raises
    ------
    ExportError
        The file is missing, not listed in the manifest, written by another
        CasADi version (both are named), changed since export (SHA-256), not a
        CasADi function (CasADi's message, naming the file), or its inputs and
        outputs differ from the manifest's.
    """
    file = Path(path)
    if not file.is_file():
        raise ExportError(f"no such exported function file: {file}")
    if manifest is None and (file.parent / MANIFEST_NAME).is_file():
        manifest = file.parent / MANIFEST_NAME
    entry = None
    if manifest is not None:
        manifest = manifest if isinstance(manifest, Mapping) else read_manifest(manifest)
        name, entry = _entry(manifest, file)
        written = entry.get("casadi_version", manifest.get("casadi_version"))
        if written != ca.__version__:
            raise ExportError(
                f"{file} was written by CasADi {written}; this is CasADi {ca.__version__}. "
                f"Re-export with this version (python -m airspring.export) or install casadi=={written}"
            )
        if "sha256" in entry and _sha256(file) != entry["sha256"]:
            raise ExportError(f"{file} is corrupt or was changed after export: its SHA-256 differs from the manifest's")
    try:
        function = ca.Function.load(str(file))
    except RuntimeError as error:
        detail = " ".join(str(error).split())
        raise ExportError(
            f"{file} is not a readable CasADi function (corrupt, truncated or not a .casadi file): {detail}"
        ) from error
    if entry is not None:
        expected_in = [r["name"] for r in entry["inputs"]]
        expected_out = [r["name"] for r in entry["outputs"]]
        if function.name_in() != expected_in or function.name_out() != expected_out:
            raise ExportError(
                f"{file} does not match its manifest entry {name!r}: inputs {function.name_in()} outputs "
                f"{function.name_out()}; manifest: inputs {expected_in} outputs {expected_out}"
            )
    return function


def load_export(folder: str | os.PathLike[str]) -> dict[str, ca.Function]:
    """Every function an export folder's manifest lists, loaded and checked, by name."""
    manifest = read_manifest(folder)
    base = Path(manifest["_path"]).parent
    return {name: load_function(base / entry["file"], manifest=manifest) for name, entry in manifest["functions"].items()}


# -- command line --------------------------------------------------------------
