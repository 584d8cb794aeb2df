"""The registry of air-spring elements: the one place a model's name is looked up.

Every element is a class of :class:`~airspring.physics.springs.base.AirSpring`
in its own module; this registry maps its :attr:`~airspring.physics.springs.base.AirSpring.name`
to the class. A problem file's ``[air_spring] model``, a rig's ``[rig]
air_spring``, ``airspring models`` and the FMU builders all ask here::

    from airspring.physics.springs.registry import element, names
    spring = element("polytropic", constants)      # an instance, the constants checked
    names()                                        # ('gensys', 'polytropic', ...)

A new model is one module with one class, added by :func:`register` (the
built-in ones below; an example in docs/extending.md); an installed package
declares its elements as entry points of :data:`ENTRY_POINT_GROUP`, found when
a name is not registered yet.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from airspring.errors import ParameterError
from airspring.physics.springs.base import AirSpring
from airspring.physics.springs.berg import Berg
from airspring.physics.springs.controlled import Controlled, Levelling
from airspring.physics.springs.gensys import Gensys
from airspring.physics.springs.nishimura import NishimuraAuxiliary
from airspring.physics.springs.polytropic import Polytropic
from airspring.physics.springs.thermodynamic import Thermodynamic
from airspring.registry import QUANTITIES

__all__ = ["element", "element_class", "names", "all_names", "register", "unregister", "load_entry_points", "DEFAULT", "BUILT_IN", "ACTIVE",
           "ENTRY_POINT_GROUP"]

_ELEMENTS: dict[str, type[AirSpring]] = {}
#: The element a problem identifies when it names none: the article's.
DEFAULT = Gensys.name
#: The elements that come with the package, in the order the reports list them.
BUILT_IN = (Gensys.name, Polytropic.name, NishimuraAuxiliary.name, Berg.name, Thermodynamic.name)
#: The active elements that come with the package (docs/control.md): registered, listed after the
#: built-in passive ones, and not yet among them, since the full car, the rig and the FMUs pass
#: no element inputs (the valve command) and the identifications are of passive springs.
ACTIVE = (Controlled.name, Levelling.name)


def register(cls: type[AirSpring], *, replace: bool = False) -> type[AirSpring]:
    """Add an element class to the registry under its ``name`` (usable as a decorator).

    The name must be a lower-case identifier not yet taken (``replace=True`` takes it
    over); the class must declare its design parameters, parameters and states, each a
    quantity of :mod:`airspring.registry`.
    """

    if not (isinstance(cls, type) and issubclass(cls, AirSpring)):
        raise ParameterError(f"register takes a subclass of AirSpring; got {cls!r}")
    name = cls.name
    if not (isinstance(name, str) and name.isidentifier() and name == name.lower()):
        raise ParameterError(f"{cls.__qualname__}.name must be a lower-case identifier; got {name!r}")
    if name in _ELEMENTS and _ELEMENTS[name] is not cls and not replace:
        raise ParameterError(f"an air-spring element named {name!r} is registered already ({_ELEMENTS[name].__qualname__})")
    for group in ("design_parameters", "parameters", "states", "outputs", "inputs"):
        unknown = [n for n in getattr(cls, group) if n not in QUANTITIES]
        if unknown:
            raise ParameterError(f"{cls.__qualname__}.{group}: {', '.join(unknown)} are not quantities of the registry; "
                                 "add them with airspring.registry.register_quantity")
    if not cls.design_parameters:
        raise ParameterError(f"{cls.__qualname__} declares no design parameters")
    _ELEMENTS[name] = cls
    return cls


def unregister(name: str) -> None:
    """Remove an element that is not built in (a test's, or an example's)."""
    if name in BUILT_IN or name in ACTIVE:
        raise ParameterError(f"{name!r} is built in and stays registered")
    _ELEMENTS.pop(name, None)


#: The entry-point group an installed package declares its elements in (docs/extending.md): each
#: entry point names an element class (its module registers it, or it is registered here).
ENTRY_POINT_GROUP = "airspring.elements"
_PLUGINS = {"loaded": False}


def load_entry_points() -> None:
    """Register the elements installed packages declare (:data:`ENTRY_POINT_GROUP`), once per process:
    so a problem file, the command line and a worker process find a user's element by its name."""
    if _PLUGINS["loaded"]:
        return
    _PLUGINS["loaded"] = True
    # importlib.metadata costs 40 ms to import; it is needed only when a name is not built in
    from importlib import metadata

    for entry in metadata.entry_points(group=ENTRY_POINT_GROUP):
        try:
            cls = entry.load()
        except Exception as error:  # the package's own error: say which entry point it was
            raise ParameterError(f"the air-spring element {entry.name!r} of entry point {entry.value!r} (group "
                                 f"{ENTRY_POINT_GROUP}) could not be loaded: {type(error).__name__}: {error}") from error
        if _ELEMENTS.get(getattr(cls, "name", None)) is not cls:
            register(cls)


def names() -> tuple[str, ...]:
    """The names of the elements a problem identifies, fits, compares and exports (installed packages'
    included), the built-in ones first. The active elements (:data:`ACTIVE`: driven by a valve
    command of their own, or fed from a supply) are not among them: the cars, the rig, the map and
    the FMUs drive a spring by its deflection alone. :func:`all_names` has every element."""
    load_entry_points()
    return (*BUILT_IN, *sorted(n for n in _ELEMENTS if n not in BUILT_IN and n not in ACTIVE))


def all_names() -> tuple[str, ...]:
    """Every registered element's name: :func:`names`, then the active ones (:data:`ACTIVE`)."""
    return (*names(), *ACTIVE)


def element_class(name: str, *, what: str = "air-spring model") -> type[AirSpring]:
    """The class registered as ``name`` (looked for among installed packages' elements when it is
    not registered yet); an error listing the names otherwise."""
    cls = _ELEMENTS.get(name) if isinstance(name, str) else None
    if cls is None and isinstance(name, str):
        load_entry_points()
        cls = _ELEMENTS.get(name)
    if cls is None:
        raise ParameterError(f"{what} must be one of {', '.join(all_names())}; got {name!r}")
    return cls


def element(name: str | AirSpring, constants: Mapping[str, Any] | None = None, **options: Any) -> AirSpring:
    """An element by name, with its constants checked (an element given is returned as it is)."""
    if isinstance(name, AirSpring):
        return name
    return element_class(name)(constants, **options)


for _cls in (Gensys, Polytropic, NishimuraAuxiliary, Berg, Thermodynamic, Controlled, Levelling):
    register(_cls)
