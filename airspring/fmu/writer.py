"""Write an FMI 2.0 FMU (Model Exchange and Co-Simulation) from two CasADi functions.

:func:`write_fmu` takes ``derivatives(x, u, p) -> xdot`` and ``outputs(x, u, p) -> y``;
CasADi's code generator writes their C, the fixed wrapper
``airspring/fmu_templates/fmu_wrapper.c`` implements ``fmi2Functions.h`` around
them, the system C compiler builds the shared library, and the archive gets
``modelDescription.xml`` (:mod:`airspring.fmu.description`),
``binaries/<platform>/`` and ``sources/``.
"""

from __future__ import annotations

import hashlib
import math
import os
import re
import shlex
import subprocess
import tempfile
import uuid
import zipfile
from collections.abc import Mapping, Sequence
from importlib import resources
from pathlib import Path
from typing import Any

import casadi as ca

from airspring.fmu.compiler import compile_command, find_c_compiler, fmi_platform
from airspring.fmu.description import model_description
from airspring.fmu.variables import DEFAULT_MAX_STEP, FmuError, scalar, variable

__all__ = ["write_fmu"]

_TEMPLATE_FILES = ("fmu_wrapper.c", "fmi2_abi.h")
_IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")


def _c_number(value: float) -> str:
    value = float(value)
    if math.isinf(value):
        return "DBL_MAX" if value > 0 else "-DBL_MAX"
    return repr(value)


def _c_array(c_type: str, name: str, values: Sequence[str]) -> str:
    body = ",\n    ".join(values) if values else "0"
    return f"static const {c_type} {name}[{max(len(values), 1)}] = {{\n    {body}\n}};\n"



def _rebuild(function: Any, role: str, name: str, sizes: Sequence[int], n_out: int,
             symbols: Sequence[Any]) -> tuple[Any, Any]:
    """``function`` as a dense SX Function ``name(x, u, p) -> column of n_out``, and its output expression."""
    if not isinstance(function, ca.Function):
        raise FmuError(f"{role} must be a casadi.Function (x, u, p) -> vector, not {type(function).__name__}")
    if function.n_in() != 3 or function.n_out() != 1:
        raise FmuError(
            f"{role} {function.name()!r} must have 3 inputs (x, u, p) and 1 output; it has "
            f"{function.n_in()} inputs and {function.n_out()} outputs"
        )
    labels = ("states x", "inputs u", "parameters p")
    arguments = []
    for i, (size, label, symbol) in enumerate(zip(sizes, labels, symbols)):
        sparsity = function.sparsity_in(i)
        if sparsity.numel() != size:
            raise FmuError(
                f"{role} {function.name()!r}: input {i} ({label}) has {sparsity.numel()} elements, "
                f"but {size} {label.split()[0]} are declared"
            )
        if size and not sparsity.is_dense():
            raise FmuError(f"{role} {function.name()!r}: input {i} ({label}) must be dense")
        arguments.append(ca.reshape(symbol, sparsity.size1(), sparsity.size2()) if size else ca.SX(sparsity))
    try:
        result = function(*arguments)
    except Exception as exc:  # CasADi raises RuntimeError with its own message
        raise FmuError(f"{role} {function.name()!r} could not be evaluated on SX symbols: {exc}") from exc
    result = ca.densify(ca.vec(ca.SX(result)))
    if result.numel() != n_out:
        raise FmuError(
            f"{role} {function.name()!r} returns {result.numel()} values, but {n_out} are declared"
        )
    rebuilt = ca.Function(name, list(symbols), [result], ["x", "u", "p"], ["xdot" if role == "derivatives" else "y"])
    if rebuilt.has_free():
        raise FmuError(
            f"{role} {function.name()!r} has free symbols {rebuilt.get_free()}: make them inputs or parameters"
        )
    return rebuilt, result


def _dependencies(expression: Any, knowns: Any, first_state_index: int, first_input_index: int,
                  nx: int) -> list[list[int]]:
    """FMI indices (1-based) of the states and inputs each row of ``expression`` depends on."""
    rows: list[list[int]] = [[] for _ in range(expression.numel())]
    if knowns.numel() == 0:
        return rows
    sparsity = ca.jacobian(expression, knowns).sparsity()
    row_index, column_index = sparsity.get_triplet()
    for row, column in zip(row_index, column_index):
        index = first_state_index + column if column < nx else first_input_index + (column - nx)
        rows[row].append(index)
    return [sorted(set(r)) for r in rows]



def write_fmu(
    path: str | os.PathLike[str],
    *,
    model_identifier: str,
    description: str,
    derivatives: Any,
    outputs: Any,
    states: Sequence[Any],
    inputs: Sequence[Any],
    parameters: Sequence[Any],
    output_variables: Sequence[Any],
    initial_states: Sequence[float] | Mapping[str, float] | None = None,
    compiler: str | os.PathLike[str] | Sequence[str] | None = None,
    max_step: float = DEFAULT_MAX_STEP,
) -> Path:
    """Write an FMI 2.0 FMU (Model Exchange and Co-Simulation) from two CasADi functions.

    Parameters
    ----------
    path : str or path-like
        The ``.fmu`` file to write (replaced if it exists), or an existing directory
        to write ``<model_identifier>.fmu`` into.
    model_identifier : str
        A C identifier: the name of the shared library and the prefix of the
        generated C functions (``<model_identifier>_derivatives``...).
    description : str
        The model's description in ``modelDescription.xml``.
    derivatives : casadi.Function
        ``(x, u, p) -> xdot``, one dense vector output with ``len(states)`` elements.
        SX functions are used as they are; MX functions are evaluated on SX
        symbols (they must not call external or non-expandable functions).
    outputs : casadi.Function
        ``(x, u, p) -> y``, one vector output with ``len(output_variables)``
        elements, in the order of ``output_variables``.
    states, inputs, parameters, output_variables : sequence of records
        :class:`FmuVariable`, or mappings / objects with its fields (``name``,
        ``unit``, ``description``, ``start``, ...). The order is the order of the
        elements of ``x``, ``u``, ``p`` and ``y``. Each state ``s`` gets a
        derivative variable ``der(s)``; a state with ``causality="output"`` is
        itself an FMI output. Parameters need a ``start`` (their default).
    initial_states : sequence of float or mapping, optional
        Start values of the states (by position or by name); overrides the
        records' ``start``; missing states start at 0.
    compiler : str, path or sequence of str, optional
        The C compiler; default ``$CC``, else ``cc``, ``gcc`` or ``clang`` on PATH.
    max_step : float
        Default of the FMI parameter ``max_step`` (s): the longest Runge-Kutta
        substep of ``fmi2DoStep`` in Co-Simulation.

    Returns
    -------
    pathlib.Path
        The path of the written FMU.

    Raises
    ------
    FmuError
        Bad arguments (names, sizes, start values), no C compiler, or a failed
        compilation (the message carries the compiler's output).
    """
    if not isinstance(model_identifier, str) or not _IDENTIFIER.match(model_identifier):
        raise FmuError(f"model_identifier {model_identifier!r} must be a C identifier (letters, digits, '_')")
    if model_identifier.startswith("fmi2"):
        raise FmuError(f"model_identifier {model_identifier!r} must not start with 'fmi2' (reserved by FMI)")
    max_step = scalar(max_step, "max_step")
    if max_step <= 0:
        raise FmuError(f"max_step = {max_step} must be positive")
    target = Path(path)
    if target.is_dir():
        target = target / f"{model_identifier}.fmu"
    if target.suffix.lower() != ".fmu":
        raise FmuError(f"the FMU path {str(target)!r} must end in .fmu (or be an existing directory)")

    state_list = [variable(r, "state") for r in states]
    input_list = [variable(r, "input") for r in inputs]
    parameter_list = [variable(r, "parameter") for r in parameters]
    output_list = [variable(r, "output") for r in output_variables]
    names = [v.name for v in (*state_list, *input_list, *parameter_list, *output_list)]
    names += [f"der({v.name})" for v in state_list] + ["max_step"]
    duplicates = sorted({n for n in names if names.count(n) > 1})
    if duplicates:
        raise FmuError(f"variable names must be unique; repeated: {duplicates} ('max_step' is reserved)")
    nx, nu, n_parameters, ny = len(state_list), len(input_list), len(parameter_list), len(output_list)
    if ny == 0 and not any(v.causality == "output" for v in state_list):
        raise FmuError("the FMU needs at least one output")

    state_starts = [float(v.start) if v.start is not None else 0.0 for v in state_list]
    if initial_states is not None:
        if isinstance(initial_states, Mapping):
            unknown = sorted(set(initial_states) - {v.name for v in state_list})
            if unknown:
                raise FmuError(f"initial_states names unknown states {unknown}")
            state_starts = [
                scalar(initial_states[v.name], f"initial state {v.name}") if v.name in initial_states else s
                for v, s in zip(state_list, state_starts)
            ]
        else:
            values = list(initial_states)
            if len(values) != nx:
                raise FmuError(f"initial_states has {len(values)} values for {nx} states")
            state_starts = [scalar(value, f"initial state {v.name}") for v, value in zip(state_list, values)]

    x = ca.SX.sym("x", nx)
    u = ca.SX.sym("u", nu)
    p = ca.SX.sym("p", n_parameters)
    derivative_function, xdot = _rebuild(
        derivatives, "derivatives", f"{model_identifier}_derivatives", (nx, nu, n_parameters), nx, (x, u, p)
    )
    output_function, y = _rebuild(
        outputs, "outputs", f"{model_identifier}_outputs", (nx, nu, n_parameters), ny, (x, u, p)
    )

    compiler_command = find_c_compiler(compiler)

    # value references = positions in one Real array; FMI indices = value reference + 1
    vr_x, vr_dx, vr_u = 0, nx, 2 * nx
    vr_p = vr_u + nu
    vr_max_step = vr_p + n_parameters
    vr_y = vr_max_step + 1
    number_of_values = vr_y + ny
    knowns = ca.vertcat(x, u)
    derivative_dependencies = _dependencies(xdot, knowns, vr_x + 1, vr_u + 1, nx)
    output_dependencies = _dependencies(y, knowns, vr_x + 1, vr_u + 1, nx)

    # ---- C configuration ----
    variable_names = (
        [v.name for v in state_list]
        + [f"der({v.name})" for v in state_list]
        + [v.name for v in input_list]
        + [v.name for v in parameter_list]
        + ["max_step"]
        + [v.name for v in output_list]
    )
    starts = (
        state_starts
        + [0.0] * nx
        + [float(v.start) if v.start is not None else 0.0 for v in input_list]
        + [float(v.start) for v in parameter_list]
        + [max_step]
        + [0.0] * ny
    )
    minima = [-math.inf] * number_of_values
    maxima = [math.inf] * number_of_values
    tunable = [0] * number_of_values
    for offset, variable_list in ((vr_u, input_list), (vr_p, parameter_list)):
        for i, v in enumerate(variable_list):
            if v.min is not None:
                minima[offset + i] = float(v.min)
            if v.max is not None:
                maxima[offset + i] = float(v.max)
    for i, v in enumerate(parameter_list):
        tunable[vr_p + i] = 1 if v.variability == "tunable" else 0
    nominals = [float(v.nominal) if v.nominal is not None else 1.0 for v in state_list]

    with tempfile.TemporaryDirectory(prefix=f"{model_identifier}_fmu_") as build:
        build_dir = Path(build)
        sources = build_dir / "sources"
        sources.mkdir()
        casadi_name = f"{model_identifier}_model"
        generator = ca.CodeGenerator(f"{casadi_name}.c", {"with_header": True})
        generator.add(derivative_function)
        generator.add(output_function)
        generator.generate(str(sources) + os.sep)
        work = [0, 0, 0, 0]
        for function in (derivative_function, output_function):
            work = [
                max(work[0], function.sz_arg()),
                max(work[1], function.sz_res()),
                max(work[2], function.sz_iw()),
                max(work[3], function.sz_w()),
            ]
        config_body = (
            f"#define NX {nx}\n#define NU {nu}\n#define NP {n_parameters}\n#define NY {ny}\n"
            f"#define VR_X {vr_x}\n#define VR_DX {vr_dx}\n#define VR_U {vr_u}\n#define VR_P {vr_p}\n"
            f"#define VR_MAX_STEP {vr_max_step}\n#define VR_Y {vr_y}\n#define NV {number_of_values}\n"
            f"#define MODEL_DERIVATIVES {model_identifier}_derivatives\n"
            f"#define MODEL_OUTPUTS {model_identifier}_outputs\n"
            f"#define MODEL_SZ_ARG {work[0]}\n#define MODEL_SZ_RES {work[1]}\n"
            f"#define MODEL_SZ_IW {work[2]}\n#define MODEL_SZ_W {work[3]}\n\n"
            + _c_array("char *const", "variable_names", [f'"{n}"' for n in variable_names])
            + _c_array("fmi2Real", "start_values", [_c_number(s) for s in starts])
            + _c_array("fmi2Real", "min_values", [_c_number(s) for s in minima])
            + _c_array("fmi2Real", "max_values", [_c_number(s) for s in maxima])
            + _c_array("unsigned char", "tunable", [str(t) for t in tunable])
            + _c_array("fmi2Real", "state_nominals", [_c_number(s) for s in nominals])
        )
        model_code = (sources / f"{casadi_name}.c").read_text()
        digest = hashlib.sha256((model_identifier + config_body + model_code).encode()).digest()
        guid = "{" + str(uuid.UUID(bytes=digest[:16])) + "}"
        config = (
            f"/* model_config.h -- written by airspring.fmu.write_fmu for {model_identifier}. */\n"
            "#ifndef MODEL_CONFIG_H\n#define MODEL_CONFIG_H\n\n"
            f'#include "{casadi_name}.h"\n\n'
            f'#define MODEL_IDENTIFIER_STRING "{model_identifier}"\n'
            f'#define MODEL_GUID "{guid}"\n'
            + config_body
            + "\n#endif /* MODEL_CONFIG_H */\n"
        )
        (sources / "model_config.h").write_text(config)
        templates = resources.files("airspring").joinpath("fmu_templates")
        for file_name in _TEMPLATE_FILES:
            (sources / file_name).write_text(templates.joinpath(file_name).read_text())

        folder, extension = fmi_platform()
        binaries = build_dir / "binaries" / folder
        binaries.mkdir(parents=True)
        library = binaries / f"{model_identifier}{extension}"
        c_files = ("fmu_wrapper.c", f"{casadi_name}.c")
        command = compile_command(compiler_command, sources, library, c_files)
        try:
            completed = subprocess.run(command, cwd=build_dir, capture_output=True, text=True, check=False)
        except OSError as exc:
            raise FmuError(f"could not run the C compiler {command[0]!r}: {exc}") from exc
        if completed.returncode != 0 or not library.is_file():
            output = (completed.stderr or completed.stdout or "").strip().splitlines()
            raise FmuError(
                f"compiling {model_identifier} failed (exit status {completed.returncode}):\n  "
                + " ".join(shlex.quote(c) for c in command)
                + "\n"
                + "\n".join(output[-40:])
            )

        xml = model_description(
            model_identifier=model_identifier,
            description=description,
            guid=guid,
            states=state_list,
            state_starts=state_starts,
            inputs=input_list,
            parameters=parameter_list,
            outputs=output_list,
            max_step=max_step,
            derivative_dependencies=derivative_dependencies,
            output_dependencies=output_dependencies,
            source_files=c_files,
        )
        target.parent.mkdir(parents=True, exist_ok=True)
        partial = target.with_name(target.name + ".partial")
        with zipfile.ZipFile(partial, "w", compression=zipfile.ZIP_DEFLATED) as archive:
            archive.writestr("modelDescription.xml", xml)
            archive.write(library, f"binaries/{folder}/{library.name}")
            for source in sorted(sources.iterdir()):
                archive.write(source, f"sources/{source.name}")
        os.replace(partial, target)
    return target
