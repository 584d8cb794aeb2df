"""The variables of an FMU and the errors of :mod:`airspring.fmu`.

:class:`FmuVariable` is one FMI variable (a state, an input, a parameter or an
output) as :func:`airspring.fmu.write_fmu` takes it; :func:`variable` turns a
record (an ``FmuVariable``, a mapping or an object with the same attributes)
into one and checks it.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

from airspring.errors import ExportError

__all__ = ["DEFAULT_MAX_STEP", "FMI_VERSION", "FmuError", "FmuVariable", "scalar", "variable"]

#: The FMI version of the FMUs written here.
FMI_VERSION = "2.0"

#: Default longest Runge-Kutta substep of ``fmi2DoStep`` (s), the FMI parameter ``max_step``.
DEFAULT_MAX_STEP = 1e-4

_VARIABLE_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_.]*\Z")


class FmuError(ExportError):
    """An FMU could not be written: bad arguments, no C compiler, or a failed build.

    An :class:`~airspring.errors.ExportError` (so an :class:`~airspring.errors.AirspringError`):
    the command line reports it as bad input, exit status 2.
    """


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


def variable(record: Any, role: str) -> FmuVariable:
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


def scalar(value: Any, role: str) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise FmuError(f"{role} = {value!r} is not a number") from None
    if not math.isfinite(number):
        raise FmuError(f"{role} = {number} is not finite")
    return number
