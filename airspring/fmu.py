"""FMI 2.0 FMUs (Model Exchange and Co-Simulation) built from CasADi functions.

An FMU (Functional Mock-up Unit) carries a model into another simulation tool:
CarMaker, Simulink, Dymola, SIMPACK, ... import it as a block. This module writes
one from two CasADi SX functions of the states ``x``, inputs ``u`` and
parameters ``p``::

    derivatives(x, u, p) -> xdot        the model equations
    outputs(x, u, p)     -> y           the outputs, one column vector

CasADi's code generator (:class:`casadi.CodeGenerator`) writes their C; a fixed C
wrapper (``airspring/fmu_templates/fmu_wrapper.c``) implements every function of
``fmi2Functions.h`` around them, with the FMI 2.0 state machine, status returns
and error messages through the importer's logger; the system C compiler builds
the shared library. The archive holds ``modelDescription.xml``,
``binaries/<platform>/<model_identifier>.<so|dylib|dll>`` and ``sources/``, the
C files needed to rebuild it on another platform
(``cc -shared -fPIC -O2 -o <model_identifier>.so *.c -lm``). The FMU does not
need FMPy or CasADi at run time: the FMI types come from the wrapper's own
header ``fmi2_abi.h`` (the same layout as the official headers).

Why FMI 2.0 and not 3.0: FMI 2.0 is the version every target tool of this
project imports today, for both Model Exchange and Co-Simulation (CarMaker,
Simulink's FMU Import block, Dymola, SIMPACK, and most HiL and co-simulation
platforms). FMI 3.0 support is still partial or missing in several of them, and
this model needs nothing 3.0 adds (clocks, arrays, binary variables, early
return).

One FMU offers both interfaces:

* **ModelExchange**: the importer's integrator integrates the continuous
  states; the FMU returns their derivatives (``fmi2GetDerivatives``). Use a
  stiff or tightly toleranced solver: the tyre and surge-pipe modes reach tens
  of hertz and the ``|v| v`` damping is not smooth at ``v = 0``.
* **CoSimulation**: ``fmi2DoStep`` integrates internally with the classical
  fixed-step fourth-order Runge-Kutta method, in equal substeps no longer than
  the FMI parameter ``max_step`` (default :data:`DEFAULT_MAX_STEP` = 1e-4 s, well
  below the periods of those modes). Inputs are held over a communication step,
  or extrapolated linearly if the importer sets their derivatives
  (``fmi2SetRealInputDerivatives``, ``canInterpolateInputs="true"``).

Variable layout (also the value references, in this order): the states, their
derivatives ``der(<state>)``, the inputs, the parameters, ``max_step``, the
computed outputs. Parameters are ``causality="parameter"``,
``variability="fixed"`` unless a record asks for ``"tunable"``; every
parameter is passed to the generated C at each evaluation, so changing one in
the importing tool changes the model. ``ModelStructure`` lists the exact
dependencies of each output and derivative on the states and inputs (from the
CasADi sparsity), so importers see which outputs have direct feedthrough.

Two ready-made FMUs use the physics of ``docs/model.md``:

* :func:`air_spring_force_element_fmu`: the GENSYS air spring (section 2) as a
  force element between body and wheel (input the deflection, output the
  force).
* :func:`quarter_car_fmu`: the passive quarter car (section 1) or the air-spring
  quarter car driven by a road.

The GENSYS coefficients are computed here by :func:`gensys_coefficients` (the
formulas of model.md section 2, written out in this module rather than imported,
so that the FMU builders do not depend on the package's model layout); they are
evaluated inside the generated C from the FMI parameters.
"""

from __future__ import annotations

import datetime
import hashlib
import math
import os
import platform
import re
import shlex
import shutil
import struct
import subprocess
import tempfile
import uuid
import xml.etree.ElementTree as ET
import zipfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from importlib import metadata, resources
from pathlib import Path
from typing import Any

import casadi as ca

from airspring.registry import CONSTANTS as REGISTRY_CONSTANTS
from airspring.registry import DESIGN_PARAMETERS as REGISTRY_DESIGN_PARAMETERS
from airspring.registry import PASSIVE_PARAMETERS as REGISTRY_PASSIVE_PARAMETERS

__all__ = [
    "AIR_SPRING_CONSTANTS",
    "DEFAULT_DESIGN",
    "DEFAULT_MAX_STEP",
    "DESIGN_PARAMETERS",
    "FMI_VERSION",
    "GENSYS_CAR_VEHICLE_PARAMETERS",
    "PASSIVE_CAR_PARAMETERS",
    "FmuError",
    "FmuVariable",
    "air_spring_force_element_fmu",
    "find_c_compiler",
    "fmi_platform",
    "gensys_coefficients",
    "gensys_force_element_equations",
    "gensys_quarter_car_equations",
    "passive_quarter_car_equations",
    "quarter_car_fmu",
    "write_fmu",
]

#: The FMI version of the FMUs written here.
FMI_VERSION = "2.0"

#: Default longest Runge-Kutta substep of ``fmi2DoStep`` (s), the FMI parameter ``max_step``.
DEFAULT_MAX_STEP = 1e-4

#: The six design parameters of the GENSYS air spring (model.md section 2), as FMI parameter
#: names, and the ten air-spring constants, named as in ``models/air_spring_constants.toml``:
#: the registry's.
DESIGN_PARAMETERS = REGISTRY_DESIGN_PARAMETERS
AIR_SPRING_CONSTANTS = REGISTRY_CONSTANTS

#: Default design of :func:`air_spring_force_element_fmu`: vector A of ``models/vector_a.toml``
#: (model.md section 6).
DEFAULT_DESIGN = {
    "initial_pressure": 5.0e5,
    "bag_diameter": 0.15,
    "bag_height": 0.2,
    "reservoir_volume": 0.02,
    "pipe_length": 2.0,
    "pipe_diameter": 0.01,
}

#: The ten parameters of the passive quarter car (model.md section 1), in FMI order: the registry's.
PASSIVE_CAR_PARAMETERS = REGISTRY_PASSIVE_PARAMETERS

#: The vehicle parameters of the air-spring quarter car (besides design and constants), in FMI order.
GENSYS_CAR_VEHICLE_PARAMETERS = (
    "sprung_mass",
    "unsprung_mass",
    "tyre_stiffness",
    "tyre_damping_coefficient",
    "tyre_spring_nonlinearity",
    "tyre_damper_nonlinearity",
)

_TEMPLATE_FILES = ("fmu_wrapper.c", "fmi2_abi.h")
_IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
_VARIABLE_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_.]*\Z")

# SI base-unit exponents of the units the built-in FMUs use (Modelica unit strings).
_BASE_UNITS: dict[str, dict[str, int]] = {
    "1": {},
    "s": {"s": 1},
    "m": {"m": 1},
    "m3": {"m": 3},
    "m/s": {"m": 1, "s": -1},
    "m/s2": {"m": 1, "s": -2},
    "kg": {"kg": 1},
    "K": {"K": 1},
    "N": {"kg": 1, "m": 1, "s": -2},
    "N/m": {"kg": 1, "s": -2},
    "N.s/m": {"kg": 1, "s": -1},
    "Pa": {"kg": 1, "m": -1, "s": -2},
    "J/(kg.K)": {"m": 2, "s": -2, "K": -1},
    "1/m2": {"m": -2},
    "s/m": {"m": -1, "s": 1},
}


class FmuError(Exception):
    """An FMU could not be written: bad arguments, no C compiler, or a failed build."""


@dataclass(frozen=True)
class FmuVariable:
    """One FMI variable: a state, an input, a parameter or an output.

    Parameters
    ----------
    name : str
        Variable name: a letter or ``_``, then letters, digits, ``_`` or ``.``.
    unit : str
        Unit string (Modelica style: ``"m"``, ``"m/s2"``, ``"N.s/m"``, ``"1"`` for
        dimensionless). Known SI units get their base-unit exponents in
        ``<UnitDefinitions>``; others are declared without them.
    description : str
        Free text shown by the importing tool.
    start : float, optional
        Start value: the default of a parameter (required), the initial value of a
        state (default 0), the initial value of an input (default 0). Not allowed
        for outputs.
    min, max : float, optional
        Bounds; the FMU rejects a parameter value outside them with ``fmi2Error``.
    nominal : float, optional
        Nominal magnitude (a state's absolute-tolerance scale in Model Exchange).
    variability : str, optional
        Parameters only: ``"fixed"`` (default; set before initialisation) or
        ``"tunable"`` (may also change between steps).
    causality : str, optional
        States only: ``"local"`` (default) or ``"output"`` to publish the state
        itself as an FMI output.
    """

    name: str
    unit: str = "1"
    description: str = ""
    start: float | None = None
    min: float | None = None
    max: float | None = None
    nominal: float | None = None
    variability: str | None = None
    causality: str | None = None


_FIELDS = tuple(f.name for f in fields(FmuVariable))


def _to_variable(record: Any, role: str) -> FmuVariable:
    """A record (FmuVariable, mapping or object with the same attributes) as an FmuVariable."""
    if isinstance(record, FmuVariable):
        variable = record
    elif isinstance(record, Mapping):
        unknown = sorted(set(record) - set(_FIELDS))
        if unknown:
            raise FmuError(f"{role} record {dict(record)!r}: unknown keys {unknown} (allowed: {list(_FIELDS)})")
        if "name" not in record:
            raise FmuError(f"{role} record {dict(record)!r} has no 'name'")
        variable = FmuVariable(**dict(record))
    elif hasattr(record, "name"):
        variable = FmuVariable(**{key: getattr(record, key) for key in _FIELDS if hasattr(record, key)})
    else:
        raise FmuError(f"{role} record {record!r}: expected an FmuVariable, a mapping or an object with a 'name'")
    if not isinstance(variable.name, str) or not _VARIABLE_NAME.match(variable.name):
        raise FmuError(
            f"{role} name {variable.name!r} is not allowed: use a letter or '_', then letters, digits, '_' or '.'"
        )
    if not isinstance(variable.unit, str) or not variable.unit or any(ch in variable.unit for ch in "\"<>&"):
        raise FmuError(f"{role} {variable.name!r}: unit {variable.unit!r} must be a non-empty plain string")
    for key in ("start", "min", "max", "nominal"):
        value = getattr(variable, key)
        if value is not None:
            try:
                number = float(value)
            except (TypeError, ValueError):
                raise FmuError(f"{role} {variable.name!r}: {key} = {value!r} is not a number") from None
            if math.isnan(number):
                raise FmuError(f"{role} {variable.name!r}: {key} is NaN")
    if variable.min is not None and variable.max is not None and float(variable.min) > float(variable.max):
        raise FmuError(f"{role} {variable.name!r}: min = {variable.min} is above max = {variable.max}")
    if variable.nominal is not None and not float(variable.nominal) > 0:
        raise FmuError(f"{role} {variable.name!r}: nominal = {variable.nominal} must be positive")
    if variable.start is not None:
        start = float(variable.start)
        if not math.isfinite(start):
            raise FmuError(f"{role} {variable.name!r}: start = {start} is not finite")
        if (variable.min is not None and start < float(variable.min)) or (
            variable.max is not None and start > float(variable.max)
        ):
            raise FmuError(
                f"{role} {variable.name!r}: start = {start} is outside [{variable.min}, {variable.max}]"
            )
    if variable.variability not in (None, "fixed", "tunable"):
        raise FmuError(
            f"{role} {variable.name!r}: variability must be 'fixed' or 'tunable', not {variable.variability!r}"
        )
    if variable.variability is not None and role != "parameter":
        raise FmuError(f"{role} {variable.name!r}: only parameters take a variability")
    if variable.causality not in (None, "local", "output"):
        raise FmuError(
            f"{role} {variable.name!r}: causality must be 'local' or 'output', not {variable.causality!r}"
        )
    if variable.causality is not None and role != "state":
        raise FmuError(f"{role} {variable.name!r}: only states take a causality")
    if role == "parameter" and variable.start is None:
        raise FmuError(f"parameter {variable.name!r} needs a start value (its default)")
    if role == "output" and variable.start is not None:
        raise FmuError(f"output {variable.name!r} is calculated by the FMU and takes no start value")
    return variable


def fmi_platform() -> tuple[str, str]:
    """The FMI 2.0 binaries folder and shared-library extension of this machine.

    Returns
    -------
    (str, str)
        For example ``("linux64", ".so")``, ``("darwin64", ".dylib")`` or
        ``("win64", ".dll")``.

    Raises
    ------
    FmuError
        On an operating system FMI 2.0 names no folder for.
    """
    bits = "64" if struct.calcsize("P") == 8 else "32"
    system = platform.system()
    if system == "Linux":
        return f"linux{bits}", ".so"
    if system == "Darwin":
        return f"darwin{bits}", ".dylib"
    if system == "Windows" or system.startswith(("CYGWIN", "MSYS", "MINGW")):
        return f"win{bits}", ".dll"
    raise FmuError(f"FMI 2.0 defines no binaries folder for the operating system {system!r}")


def find_c_compiler(compiler: str | os.PathLike[str] | Sequence[str] | None = None) -> list[str]:
    """The C compiler command: ``compiler``, else ``$CC``, else ``cc``, ``gcc`` or ``clang`` on PATH.

    Parameters
    ----------
    compiler : str, path or sequence of str, optional
        A program name or path, possibly with options (``"gcc -m64"``), or the
        command as a list.

    Returns
    -------
    list of str
        The command, its first element resolved to a full path.

    Raises
    ------
    FmuError
        If the named compiler does not exist, or if none is given and none is on PATH.
    """
    if compiler is not None:
        source = "the compiler argument"
        words = [str(compiler)] if isinstance(compiler, os.PathLike) else compiler
    elif os.environ.get("CC", "").strip():
        source = "the CC environment variable"
        words = os.environ["CC"]
    else:
        for name in ("cc", "gcc", "clang"):
            found = shutil.which(name)
            if found:
                return [found]
        raise FmuError(
            "no C compiler found: none of cc, gcc, clang is on PATH. Install one (Debian/Ubuntu: "
            "'apt-get install gcc'; macOS: 'xcode-select --install'; Windows: MinGW-w64), set the CC "
            "environment variable, or pass compiler=..."
        )
    if isinstance(words, str):
        words = shlex.split(words, posix=os.name != "nt")
    words = [str(word) for word in words]
    if not words or not words[0]:
        raise FmuError(f"the C compiler from {source} is empty")
    found = shutil.which(words[0])
    if found is None:
        raise FmuError(
            f"C compiler {words[0]!r} (from {source}) was not found: install it, fix the path, or unset CC "
            "to use cc/gcc/clang from PATH"
        )
    return [found, *words[1:]]


def _compile_command(compiler: list[str], sources: Path, library: Path, c_files: Sequence[str]) -> list[str]:
    name = Path(compiler[0]).name.lower()
    files = [str(sources / f) for f in c_files]
    if name in ("cl", "cl.exe", "clang-cl", "clang-cl.exe"):  # MSVC-style command line
        return [*compiler, "/nologo", "/O2", "/LD", f"/I{sources}", *files, f"/Fe{library}"]
    command = [*compiler, "-shared", "-O2", "-fvisibility=hidden", "-I", str(sources), "-o", str(library), *files]
    if platform.system() != "Windows":
        command.insert(len(compiler) + 1, "-fPIC")
    return [*command, "-lm"]


def _c_number(value: float) -> str:
    value = float(value)
    if math.isinf(value):
        return "DBL_MAX" if value > 0 else "-DBL_MAX"
    return repr(value)


def _c_array(c_type: str, name: str, values: Sequence[str]) -> str:
    body = ",\n    ".join(values) if values else "0"
    return f"static const {c_type} {name}[{max(len(values), 1)}] = {{\n    {body}\n}};\n"


def _scalar(value: Any, role: str) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise FmuError(f"{role} = {value!r} is not a number") from None
    if not math.isfinite(number):
        raise FmuError(f"{role} = {number} is not finite")
    return number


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


def _add_real(parent: Any, *, name: str, vr: int, description: str, causality: str, variability: str,
              initial: str | None, unit: str | None = None, start: float | None = None,
              derivative: int | None = None, nominal: float | None = None, minimum: float | None = None,
              maximum: float | None = None) -> None:
    attributes = {"name": name, "valueReference": str(vr)}
    if description:
        attributes["description"] = description
    attributes["causality"] = causality
    attributes["variability"] = variability
    if initial is not None:
        attributes["initial"] = initial
    element = ET.SubElement(parent, "ScalarVariable", attributes)
    real = {}
    if unit is not None:
        real["unit"] = unit
    if derivative is not None:
        real["derivative"] = str(derivative)
    if minimum is not None:
        real["min"] = repr(float(minimum))
    if maximum is not None:
        real["max"] = repr(float(maximum))
    if nominal is not None:
        real["nominal"] = repr(float(nominal))
    if start is not None:
        real["start"] = repr(float(start))
    ET.SubElement(element, "Real", real)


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
    max_step = _scalar(max_step, "max_step")
    if max_step <= 0:
        raise FmuError(f"max_step = {max_step} must be positive")
    target = Path(path)
    if target.is_dir():
        target = target / f"{model_identifier}.fmu"
    if target.suffix.lower() != ".fmu":
        raise FmuError(f"the FMU path {str(target)!r} must end in .fmu (or be an existing directory)")

    state_list = [_to_variable(r, "state") for r in states]
    input_list = [_to_variable(r, "input") for r in inputs]
    parameter_list = [_to_variable(r, "parameter") for r in parameters]
    output_list = [_to_variable(r, "output") for r in output_variables]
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
                _scalar(initial_states[v.name], f"initial state {v.name}") if v.name in initial_states else s
                for v, s in zip(state_list, state_starts)
            ]
        else:
            values = list(initial_states)
            if len(values) != nx:
                raise FmuError(f"initial_states has {len(values)} values for {nx} states")
            state_starts = [_scalar(value, f"initial state {v.name}") for v, value in zip(state_list, values)]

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
        command = _compile_command(compiler_command, sources, library, c_files)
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

        xml = _model_description(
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


def _model_description(
    *,
    model_identifier: str,
    description: str,
    guid: str,
    states: Sequence[FmuVariable],
    state_starts: Sequence[float],
    inputs: Sequence[FmuVariable],
    parameters: Sequence[FmuVariable],
    outputs: Sequence[FmuVariable],
    max_step: float,
    derivative_dependencies: Sequence[Sequence[int]],
    output_dependencies: Sequence[Sequence[int]],
    source_files: Sequence[str],
) -> bytes:
    """The ``modelDescription.xml`` of :func:`write_fmu`, as UTF-8 bytes."""
    try:
        airspring_version = metadata.version("airspring")
    except metadata.PackageNotFoundError:  # a source checkout: the description still names the tool
        airspring_version = "unknown version"
    nx, nu, n_parameters = len(states), len(inputs), len(parameters)
    cs_note = (
        f"CoSimulation: fmi2DoStep integrates with the classical fixed-step 4th-order Runge-Kutta method "
        f"in substeps no longer than the parameter max_step (default {max_step:g} s); inputs are held "
        "over a step or extrapolated linearly from fmi2SetRealInputDerivatives."
    )
    root = ET.Element(
        "fmiModelDescription",
        {
            "fmiVersion": FMI_VERSION,
            "modelName": model_identifier,
            "guid": guid,
            "description": f"{description.strip()} {cs_note}".strip(),
            "generationTool": f"airspring {airspring_version} (airspring.fmu) with CasADi {ca.__version__}",
            "generationDateAndTime": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
            "variableNamingConvention": "flat",
            "numberOfEventIndicators": "0",
        },
    )
    common = {"modelIdentifier": model_identifier, "canGetAndSetFMUstate": "true", "canSerializeFMUstate": "true",
              "providesDirectionalDerivative": "false", "canBeInstantiatedOnlyOncePerProcess": "false",
              "canNotUseMemoryManagementFunctions": "false", "needsExecutionTool": "false"}
    model_exchange = ET.SubElement(root, "ModelExchange", {**common, "completedIntegratorStepNotNeeded": "true"})
    co_simulation = ET.SubElement(
        root,
        "CoSimulation",
        {**common, "canHandleVariableCommunicationStepSize": "true", "canInterpolateInputs": "true",
         "maxOutputDerivativeOrder": "0", "canRunAsynchronuously": "false"},
    )
    for element in (model_exchange, co_simulation):
        files = ET.SubElement(element, "SourceFiles")
        for name in source_files:
            ET.SubElement(files, "File", {"name": name})

    units = sorted({v.unit for v in (*states, *inputs, *parameters, *outputs)} | {"s"})
    unit_definitions = ET.SubElement(root, "UnitDefinitions")
    for unit in units:
        element = ET.SubElement(unit_definitions, "Unit", {"name": unit})
        if unit in _BASE_UNITS:
            ET.SubElement(element, "BaseUnit", {k: str(e) for k, e in _BASE_UNITS[unit].items()})

    categories = ET.SubElement(root, "LogCategories")
    for name, text in (
        ("logStatusError", "Errors (always reported)"),
        ("logStatusWarning", "Warnings"),
        ("logCalls", "Every FMI function call"),
    ):
        ET.SubElement(categories, "Category", {"name": name, "description": text})
    ET.SubElement(root, "DefaultExperiment", {"startTime": "0.0", "stopTime": "1.0", "tolerance": "1e-06",
                                               "stepSize": "0.001"})

    variables = ET.SubElement(root, "ModelVariables")
    vr = 0
    for v, start in zip(states, state_starts):
        _add_real(variables, name=v.name, vr=vr, description=v.description,
                  causality="output" if v.causality == "output" else "local", variability="continuous",
                  initial="exact", unit=v.unit, start=start, nominal=v.nominal, minimum=v.min, maximum=v.max)
        vr += 1
    for i, v in enumerate(states):
        _add_real(variables, name=f"der({v.name})", vr=vr, description=f"time derivative of {v.name}",
                  causality="local", variability="continuous", initial=None, unit=_derivative_unit(v.unit),
                  derivative=i + 1)
        vr += 1
    for v in inputs:
        _add_real(variables, name=v.name, vr=vr, description=v.description, causality="input",
                  variability="continuous", initial=None, unit=v.unit,
                  start=float(v.start) if v.start is not None else 0.0, minimum=v.min, maximum=v.max)
        vr += 1
    for v in parameters:
        _add_real(variables, name=v.name, vr=vr, description=v.description, causality="parameter",
                  variability=v.variability or "fixed", initial="exact", unit=v.unit, start=float(v.start),
                  minimum=v.min, maximum=v.max)
        vr += 1
    _add_real(variables, name="max_step", vr=vr, description=(
        "CoSimulation only: longest substep of the fixed-step RK4 integration inside fmi2DoStep"),
        causality="parameter", variability="fixed", initial="exact", unit="s", start=max_step,
        minimum=0.0)
    vr += 1
    for v in outputs:
        _add_real(variables, name=v.name, vr=vr, description=v.description, causality="output",
                  variability="continuous", initial=None, unit=v.unit, minimum=v.min, maximum=v.max)
        vr += 1
    # the unit of a derivative is not always in the unit list: declare what was used
    used = {element.get("unit") for element in root.iter("Real")} - {None}
    for unit in sorted(used - set(units)):
        element = ET.SubElement(unit_definitions, "Unit", {"name": unit})
        if unit in _BASE_UNITS:
            ET.SubElement(element, "BaseUnit", {k: str(e) for k, e in _BASE_UNITS[unit].items()})
    _sort_children(unit_definitions)

    structure = ET.SubElement(root, "ModelStructure")
    first_output = 2 * nx + nu + n_parameters + 2  # FMI index of the first computed output
    output_entries = [(i + 1, [i + 1]) for i, v in enumerate(states) if v.causality == "output"]
    output_entries += [(first_output + i, deps) for i, deps in enumerate(output_dependencies)]
    outputs_element = ET.SubElement(structure, "Outputs")
    for index, deps in output_entries:
        ET.SubElement(outputs_element, "Unknown", {"index": str(index), "dependencies": " ".join(map(str, deps))})
    if nx:
        derivatives_element = ET.SubElement(structure, "Derivatives")
        for i, deps in enumerate(derivative_dependencies):
            ET.SubElement(derivatives_element, "Unknown",
                          {"index": str(nx + i + 1), "dependencies": " ".join(map(str, deps))})
    # initial unknowns: the derivatives and the computed outputs (initial="calculated"), by index
    initial_element = ET.SubElement(structure, "InitialUnknowns")
    for index in [nx + i + 1 for i in range(nx)] + [first_output + i for i in range(len(outputs))]:
        ET.SubElement(initial_element, "Unknown", {"index": str(index)})

    ET.indent(root, space="  ")
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def _derivative_unit(unit: str) -> str:
    """The unit of the time derivative of a quantity in ``unit`` (Modelica style)."""
    table = {"m": "m/s", "m/s": "m/s2", "1": "1/s", "rad": "rad/s", "rad/s": "rad/s2"}
    if unit in table:
        return table[unit]
    return f"({unit})/s"


def _sort_children(element: Any) -> None:
    children = sorted(element, key=lambda child: child.get("name"))
    for child in list(element):
        element.remove(child)
    element.extend(children)


# -------------------------------------------------------------------------------------------------
# The physics (model.md sections 1 and 2). Small functions, so that the package's own model
# builders can replace them.
# -------------------------------------------------------------------------------------------------


def gensys_coefficients(design: Mapping[str, Any], constants: Mapping[str, Any]) -> dict[str, Any]:
    """The GENSYS coefficients of model.md section 2, on numbers or CasADi symbols.

    ::

        A_e = pi D_b^2 / 4,  V_b = A_e h_b,  A_s = pi d_s^2 / 4,  rho = p_i / (R T)
        C_z1 = n p_i A_e^2 / (V_b + V_r),    C_z2 = C_z1 V_r / V_b
        k = (A_e / A_s) V_r / (V_b + V_r),   M = rho l_s A_s k^2
        K_tot = f l_s / d_s + K_c + K_en + n_b K_b,  b_s = rho K_tot A_s / 2,  b_z = b_s k^(1 + beta)

    Parameters
    ----------
    design : mapping
        The six :data:`DESIGN_PARAMETERS` (SI units, ``initial_pressure`` absolute).
    constants : mapping
        The ten :data:`AIR_SPRING_CONSTANTS`.

    Returns
    -------
    dict
        ``C_z1`` (N/m), ``C_z2`` (N/m), ``M`` (kg), ``b_z`` (N (s/m)^beta), ``k``,
        ``rho`` (kg/m^3), ``K_tot``.
    """
    pressure = design["initial_pressure"]
    bag_area = math.pi * design["bag_diameter"] ** 2 / 4
    bag_volume = bag_area * design["bag_height"]
    reservoir_volume = design["reservoir_volume"]
    pipe_area = math.pi * design["pipe_diameter"] ** 2 / 4
    density = pressure / (constants["gas_constant"] * constants["temperature"])
    low_frequency_stiffness = constants["polytropic_index"] * pressure * bag_area**2 / (bag_volume + reservoir_volume)
    series_stiffness = low_frequency_stiffness * reservoir_volume / bag_volume
    lever = (bag_area / pipe_area) * reservoir_volume / (bag_volume + reservoir_volume)
    pipe_air_mass = density * design["pipe_length"] * pipe_area * lever**2
    loss = (
        constants["friction_factor"] * design["pipe_length"] / design["pipe_diameter"]
        + constants["contraction_loss"]
        + constants["enlargement_loss"]
        + constants["bend_count"] * constants["bend_loss"]
    )
    pipe_damping = density * loss * pipe_area / 2
    damping = pipe_damping * lever ** (1 + constants["flow_exponent"])
    return {
        "C_z1": low_frequency_stiffness,
        "C_z2": series_stiffness,
        "M": pipe_air_mass,
        "b_z": damping,
        "k": lever,
        "rho": density,
        "K_tot": loss,
    }


def _sgnpow(velocity: Any, exponent: Any) -> Any:
    """``|v|^beta sign(v)`` written as ``v |v|^(beta - 1)``: exact (``v |v|`` for beta = 2), not smoothed."""
    return velocity * ca.fabs(velocity) ** (exponent - 1)


def _sgnsq(velocity: Any) -> Any:
    """``v |v|``, the article's ``v^2 sgn(v)``."""
    return velocity * ca.fabs(velocity)


def _tyre_force(deflection: Any, rate: Any, values: Mapping[str, Any]) -> Any:
    """``F_t = k_t (e + zeta_t e^3) + c_t (e' + zeta_tc e'|e'|)``, positive when the tyre is stretched."""
    return values["tyre_stiffness"] * (deflection + values["tyre_spring_nonlinearity"] * deflection**3) + values[
        "tyre_damping_coefficient"
    ] * (rate + values["tyre_damper_nonlinearity"] * _sgnsq(rate))


def _gensys_branch(deflection: Any, internal: Any, internal_rate: Any, values: Mapping[str, Any]) -> tuple[Any, Any]:
    """The GENSYS force ``F_a`` and the acceleration of the internal coordinate ``w''``."""
    coefficients = gensys_coefficients(values, values)
    branch = coefficients["C_z2"] * (deflection - internal)
    force = coefficients["C_z1"] * deflection + branch
    internal_acceleration = (branch - coefficients["b_z"] * _sgnpow(internal_rate, values["flow_exponent"])) / (
        coefficients["M"]
    )
    return force, internal_acceleration


def _symbols(names: Sequence[str]) -> tuple[Any, dict[str, Any]]:
    vector = ca.SX.sym("p", len(names))
    return vector, {name: vector[i] for i, name in enumerate(names)}


def gensys_force_element_equations() -> tuple[Any, Any, tuple[str, ...]]:
    """The GENSYS air spring as a force element: ``(derivatives, outputs, parameter names)``.

    States ``x = [w, w']`` (internal coordinate and its rate), inputs
    ``u = [d, d']`` (deflection and its rate; ``d'`` is unused), parameters the
    six design parameters then the ten constants::

        F_a    = C_z1 d + C_z2 (d - w)
        M w''  = C_z2 (d - w) - b_z |w'|^beta sign(w')

    Returns
    -------
    (casadi.Function, casadi.Function, tuple of str)
        ``derivatives(x, u, p) -> [w', w'']``, ``outputs(x, u, p) -> [F_a]`` and the
        parameter order.
    """
    names = (*DESIGN_PARAMETERS, *AIR_SPRING_CONSTANTS)
    x = ca.SX.sym("x", 2)
    u = ca.SX.sym("u", 2)
    p, values = _symbols(names)
    force, internal_acceleration = _gensys_branch(u[0], x[0], x[1], values)
    derivatives = ca.Function("derivatives", [x, u, p], [ca.vertcat(x[1], internal_acceleration)])
    outputs = ca.Function("outputs", [x, u, p], [force])
    return derivatives, outputs, names


def passive_quarter_car_equations() -> tuple[Any, Any, tuple[str, ...]]:
    """The passive quarter car (model.md section 1): ``(derivatives, outputs, parameter names)``.

    States ``x = [z_s, z_u, v_s, v_u]``, inputs ``u = [z_r, v_r]``, parameters
    :data:`PASSIVE_CAR_PARAMETERS`, exact ``v |v|`` dampers::

        F_s = k_s (d + zeta_s d^3) + c_s (d' + zeta_c d'|d'|),   d = z_s - z_u
        F_t = k_t (e + zeta_t e^3) + c_t (e' + zeta_tc e'|e'|),  e = z_u - z_r
        m_s z_s'' = -F_s,   m_u z_u'' = F_s - F_t

    ``outputs`` returns ``[z_s'', d, F_t]`` (body acceleration, suspension
    deflection, tyre force); the body displacement is the state ``z_s`` itself.
    """
    names = PASSIVE_CAR_PARAMETERS
    x = ca.SX.sym("x", 4)
    u = ca.SX.sym("u", 2)
    p, v = _symbols(names)
    body, wheel, body_rate, wheel_rate = x[0], x[1], x[2], x[3]
    deflection = body - wheel
    deflection_rate = body_rate - wheel_rate
    spring = v["spring_stiffness"] * (deflection + v["spring_nonlinearity"] * deflection**3) + v[
        "damping_coefficient"
    ] * (deflection_rate + v["damper_nonlinearity"] * _sgnsq(deflection_rate))
    tyre = _tyre_force(wheel - u[0], wheel_rate - u[1], v)
    body_acceleration = -spring / v["sprung_mass"]
    wheel_acceleration = (spring - tyre) / v["unsprung_mass"]
    derivatives = ca.Function(
        "derivatives", [x, u, p], [ca.vertcat(body_rate, wheel_rate, body_acceleration, wheel_acceleration)]
    )
    outputs = ca.Function("outputs", [x, u, p], [ca.vertcat(body_acceleration, deflection, tyre)])
    return derivatives, outputs, names


def gensys_quarter_car_equations() -> tuple[Any, Any, tuple[str, ...]]:
    """The air-spring quarter car (model.md section 2): ``(derivatives, outputs, parameter names)``.

    States ``x = [z_s, z_u, w, v_s, v_u, w']``, inputs ``u = [z_r, v_r]``,
    parameters the six design parameters, the ten constants, then
    :data:`GENSYS_CAR_VEHICLE_PARAMETERS`::

        d = z_s - z_u,  F_a = C_z1 d + C_z2 (d - w)
        M w'' = C_z2 (d - w) - b_z |w'|^beta sign(w')
        m_s z_s'' = -F_a,   m_u z_u'' = F_a - F_t

    ``outputs`` returns ``[z_s'', d, F_t]``.
    """
    names = (*DESIGN_PARAMETERS, *AIR_SPRING_CONSTANTS, *GENSYS_CAR_VEHICLE_PARAMETERS)
    x = ca.SX.sym("x", 6)
    u = ca.SX.sym("u", 2)
    p, v = _symbols(names)
    body, wheel, internal, body_rate, wheel_rate, internal_rate = (x[i] for i in range(6))
    deflection = body - wheel
    spring, internal_acceleration = _gensys_branch(deflection, internal, internal_rate, v)
    tyre = _tyre_force(wheel - u[0], wheel_rate - u[1], v)
    body_acceleration = -spring / v["sprung_mass"]
    wheel_acceleration = (spring - tyre) / v["unsprung_mass"]
    derivatives = ca.Function(
        "derivatives",
        [x, u, p],
        [ca.vertcat(body_rate, wheel_rate, internal_rate,
                    body_acceleration, wheel_acceleration, internal_acceleration)],
    )
    outputs = ca.Function("outputs", [x, u, p], [ca.vertcat(body_acceleration, deflection, tyre)])
    return derivatives, outputs, names


# -------------------------------------------------------------------------------------------------
# Variable records of the built-in FMUs
# -------------------------------------------------------------------------------------------------

_PARAMETER_INFO: dict[str, tuple[str, str, float | None, float | None]] = {
    # name: (unit, description, min, max)
    "initial_pressure": ("Pa", "p_i: initial pressure in bag and reservoir, absolute", 0.0, None),
    "bag_diameter": ("m", "D_b: effective diameter of the air bag", 0.0, None),
    "bag_height": ("m", "h_b: bag height (bag volume V_b = A_e h_b)", 0.0, None),
    "reservoir_volume": ("m3", "V_r: auxiliary reservoir volume", 0.0, None),
    "pipe_length": ("m", "l_s: surge-pipe length", 0.0, None),
    "pipe_diameter": ("m", "d_s: surge-pipe inner diameter", 0.0, None),
    "polytropic_index": ("1", "n: polytropic index (1 isothermal, 1.4 adiabatic air)", 1.0, 1.67),
    "gas_constant": ("J/(kg.K)", "R: specific gas constant of air", 0.0, None),
    "temperature": ("K", "T: air temperature", 0.0, None),
    "atmospheric_pressure": ("Pa", ("p_atm: atmospheric pressure (not used by the GENSYS force; kept "
                                    "with the other constants for the static-load check)"), 0.0, None),
    "flow_exponent": ("1", "beta: pipe-flow exponent of the loss |w'|^beta (2 turbulent, 1 linear)", 1.0, 3.0),
    "friction_factor": ("1", "f: Darcy friction factor of the pipe", 0.0, None),
    "contraction_loss": ("1", "K_c: entrance (contraction) loss coefficient", 0.0, None),
    "enlargement_loss": ("1", "K_en: exit (enlargement) loss coefficient", 0.0, None),
    "bend_count": ("1", "n_b: number of pipe bends (an integer, carried as a Real)", 0.0, None),
    "bend_loss": ("1", "K_b: loss coefficient of one bend", 0.0, None),
    "sprung_mass": ("kg", "m_s: sprung (body) mass of the corner", 0.0, None),
    "unsprung_mass": ("kg", "m_u: unsprung (wheel) mass", 0.0, None),
    "spring_stiffness": ("N/m", "k_s: suspension spring stiffness", None, None),
    "damping_coefficient": ("N.s/m", "c_s: suspension damping coefficient", None, None),
    "tyre_stiffness": ("N/m", "k_t: tyre stiffness", None, None),
    "tyre_damping_coefficient": ("N.s/m", "c_t: tyre damping coefficient", None, None),
    "spring_nonlinearity": ("1/m2", "zeta_s: cubic term of the spring, k_s (d + zeta_s d^3)", None, None),
    "damper_nonlinearity": ("s/m", "zeta_c: quadratic term of the damper, c_s (d' + zeta_c d'|d'|)", None, None),
    "tyre_spring_nonlinearity": ("1/m2", "zeta_t: cubic term of the tyre spring", None, None),
    "tyre_damper_nonlinearity": ("s/m", "zeta_tc: quadratic term of the tyre damper", None, None),
}


#: Nominal magnitudes of the suspension states (m, m/s): the scale of a Model Exchange
#: importer's absolute tolerance (FMPy uses relative tolerance x nominal).
_NOMINAL = {"m": 0.01, "m/s": 0.1}


def _parameter_records(names: Sequence[str], values: Mapping[str, Any]) -> list[FmuVariable]:
    records = []
    for name in names:
        unit, description, minimum, maximum = _PARAMETER_INFO[name]
        records.append(
            FmuVariable(name=name, unit=unit, description=description, start=_scalar(values[name], name),
                        min=minimum, max=maximum)
        )
    return records


def _check_names(values: Any, expected: Sequence[str], what: str) -> dict[str, Any]:
    if not isinstance(values, Mapping):
        raise FmuError(f"{what} must be a mapping of name -> value, not {type(values).__name__}")
    missing = [n for n in expected if n not in values]
    unknown = sorted(set(values) - set(expected))
    if missing or unknown:
        parts = []
        if missing:
            parts.append(f"missing {', '.join(missing)}")
        if unknown:
            parts.append(f"unknown {', '.join(unknown)}")
        raise FmuError(f"{what}: " + "; ".join(parts) + f" (expected exactly: {', '.join(expected)})")
    return {n: _scalar(values[n], f"{what} {n}") for n in expected}


def air_spring_force_element_fmu(
    path: str | os.PathLike[str],
    *,
    constants: Mapping[str, float],
    design: Mapping[str, float] | None = None,
    model: str = "gensys",
    model_identifier: str = "air_spring_gensys",
    compiler: str | os.PathLike[str] | Sequence[str] | None = None,
    max_step: float = DEFAULT_MAX_STEP,
) -> Path:
    """Write the GENSYS air spring as a force-element FMU (model.md section 2).

    Connect it between body and wheel: input the suspension deflection
    ``d = z_s - z_u`` (m, extension positive), output the force ``F_a`` (N)::

        F_a   = C_z1 d + C_z2 (d - w)
        M w'' = C_z2 (d - w) - b_z |w'|^beta sign(w')      (exact, not smoothed)

    ``F_a`` is positive when the spring is extended from rest (``d > 0``): it then
    pulls the body down (force ``-F_a`` on the body, ``+F_a`` on the wheel). It is
    the dynamic force about static equilibrium; add the static load yourself.
    The states ``internal_displacement`` (``w``, m) and ``internal_velocity``
    (``w'``, m/s) start at 0 (spring at rest).

    The FMI parameters are the six design parameters (``initial_pressure`` Pa
    absolute, ``bag_diameter`` m, ``bag_height`` m, ``reservoir_volume`` m^3,
    ``pipe_length`` m, ``pipe_diameter`` m), the ten constants (names as in
    ``models/air_spring_constants.toml``) and ``max_step``. ``C_z1, C_z2, M, b_z``
    are computed inside the FMU from them (:func:`gensys_coefficients`), so a
    parameter changed in the importing tool changes the spring.

    The input ``deflection_rate`` (m/s) is accepted for tools that connect both
    deflection and rate, and unused: the GENSYS force depends on the rate only
    through the internal state.

    Parameters
    ----------
    path : str or path-like
        The ``.fmu`` file (or an existing directory).
    constants : mapping
        The ten :data:`AIR_SPRING_CONSTANTS` (defaults of the FMI parameters), e.g.
        the values of ``models/air_spring_constants.toml``.
    design : mapping, optional
        The six :data:`DESIGN_PARAMETERS` (defaults of the FMI parameters); default
        :data:`DEFAULT_DESIGN` (vector A).
    model : {"gensys"}
        The air-spring model; only ``"gensys"`` exists so far.
    model_identifier : str
        Name of the shared library and prefix of the C symbols.
    compiler : str, path or sequence of str, optional
        The C compiler (see :func:`find_c_compiler`).
    max_step : float
        Default of the FMI parameter ``max_step`` (s), the RK4 substep of Co-Simulation.

    Returns
    -------
    pathlib.Path
        The written FMU.

    Raises
    ------
    FmuError
        An unknown model, missing or unknown names in ``constants`` or ``design``,
        a value out of range, no C compiler or a failed build.
    """
    if model != "gensys":
        raise FmuError(f"model {model!r} is not available; the force element supports: 'gensys'")
    constant_values = _check_names(constants, AIR_SPRING_CONSTANTS, "constants")
    design_values = _check_names(DEFAULT_DESIGN if design is None else design, DESIGN_PARAMETERS, "design")
    derivatives, outputs, names = gensys_force_element_equations()
    values = {**design_values, **constant_values}
    return write_fmu(
        path,
        model_identifier=model_identifier,
        description=(
            "GENSYS (Nishimura) air spring as a force element: bag, surge pipe and reservoir "
            "(airspring, model.md section 2). Input the deflection d = z_s - z_u (extension positive); "
            "output the dynamic force F_a = C_z1 d + C_z2 (d - w), positive in extension."
        ),
        derivatives=derivatives,
        outputs=outputs,
        states=[
            FmuVariable("internal_displacement", "m",
                        "w: internal coordinate of the series branch (pipe-air displacement divided by k)",
                        nominal=_NOMINAL["m"]),
            FmuVariable("internal_velocity", "m/s", "w': rate of the internal coordinate",
                        nominal=_NOMINAL["m/s"]),
        ],
        inputs=[
            FmuVariable("deflection", "m", "d = z_s - z_u: suspension deflection, extension positive"),
            FmuVariable("deflection_rate", "m/s",
                        "d': accepted for tools that connect it, not used (the force depends on the "
                        "rate only through the internal state)"),
        ],
        parameters=_parameter_records(names, values),
        output_variables=[
            FmuVariable("force", "N", "F_a = C_z1 d + C_z2 (d - w): dynamic air-spring force, positive when "
                        "extended (pulls the body down and the wheel up)"),
        ],
        compiler=compiler,
        max_step=max_step,
    )


def quarter_car_fmu(
    path: str | os.PathLike[str],
    *,
    car: str,
    parameters: Mapping[str, float],
    model_identifier: str | None = None,
    compiler: str | os.PathLike[str] | Sequence[str] | None = None,
    max_step: float = DEFAULT_MAX_STEP,
) -> Path:
    """Write a quarter car driven by the road as an FMU.

    Inputs ``road_displacement`` (m) and ``road_rate`` (m/s); outputs
    ``body_displacement`` (m, the state ``z_s``), ``body_acceleration`` (m/s^2),
    ``suspension_deflection`` (m, ``z_s - z_u``) and ``tyre_force`` (N,
    ``F_t``, positive when the tyre is stretched). Displacements are measured from
    static equilibrium, upward positive; all states start at 0.

    Parameters
    ----------
    path : str or path-like
        The ``.fmu`` file (or an existing directory).
    car : {"passive", "gensys"}
        ``"passive"``: the passive car of model.md section 1, parameters
        :data:`PASSIVE_CAR_PARAMETERS`. ``"gensys"``: the air-spring car of
        section 2, parameters the six design parameters, the ten air-spring
        constants and :data:`GENSYS_CAR_VEHICLE_PARAMETERS`.
    parameters : mapping
        Exactly the parameters of that car: the defaults of the FMI parameters.
    model_identifier : str, optional
        Default ``"quarter_car_passive"`` or ``"quarter_car_gensys"``.
    compiler : str, path or sequence of str, optional
        The C compiler (see :func:`find_c_compiler`).
    max_step : float
        Default of the FMI parameter ``max_step`` (s), the RK4 substep of Co-Simulation.

    Returns
    -------
    pathlib.Path
        The written FMU.

    Raises
    ------
    FmuError
        An unknown car, missing or unknown parameter names, no C compiler or a
        failed build.
    """
    if car == "passive":
        derivatives, outputs, names = passive_quarter_car_equations()
        state_records = [
            FmuVariable("body_displacement", "m", "z_s: body displacement from static equilibrium, upward",
                        causality="output", nominal=_NOMINAL["m"]),
            FmuVariable("wheel_displacement", "m", "z_u: wheel displacement from static equilibrium, upward",
                        nominal=_NOMINAL["m"]),
            FmuVariable("body_velocity", "m/s", "v_s = z_s'", nominal=_NOMINAL["m/s"]),
            FmuVariable("wheel_velocity", "m/s", "v_u = z_u'", nominal=_NOMINAL["m/s"]),
        ]
        description = "Passive quarter car (airspring, model.md section 1), driven by the road."
    elif car == "gensys":
        derivatives, outputs, names = gensys_quarter_car_equations()
        state_records = [
            FmuVariable("body_displacement", "m", "z_s: body displacement from static equilibrium, upward",
                        causality="output", nominal=_NOMINAL["m"]),
            FmuVariable("wheel_displacement", "m", "z_u: wheel displacement from static equilibrium, upward",
                        nominal=_NOMINAL["m"]),
            FmuVariable("internal_displacement", "m", "w: internal coordinate of the air spring's series branch",
                        nominal=_NOMINAL["m"]),
            FmuVariable("body_velocity", "m/s", "v_s = z_s'", nominal=_NOMINAL["m/s"]),
            FmuVariable("wheel_velocity", "m/s", "v_u = z_u'", nominal=_NOMINAL["m/s"]),
            FmuVariable("internal_velocity", "m/s", "w'", nominal=_NOMINAL["m/s"]),
        ]
        description = "Quarter car on a GENSYS air spring (airspring, model.md section 2), driven by the road."
    else:
        raise FmuError(f"car {car!r} is not available; choose 'passive' or 'gensys'")
    values = _check_names(parameters, names, f"{car} quarter-car parameters")
    return write_fmu(
        path,
        model_identifier=model_identifier or f"quarter_car_{car}",
        description=description,
        derivatives=derivatives,
        outputs=outputs,
        states=state_records,
        inputs=[
            FmuVariable("road_displacement", "m", "z_r: road height under the tyre"),
            FmuVariable("road_rate", "m/s", "v_r = z_r': rate of the road height"),
        ],
        parameters=_parameter_records(names, values),
        output_variables=[
            FmuVariable("body_acceleration", "m/s2", "z_s'': body acceleration"),
            FmuVariable("suspension_deflection", "m", "d = z_s - z_u, extension positive"),
            FmuVariable("tyre_force", "N", "F_t: dynamic tyre force, positive when the tyre is stretched"),
        ],
        compiler=compiler,
        max_step=max_step,
    )
