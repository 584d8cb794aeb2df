"""Air-spring elements: one interface (:mod:`.base`), one class per model, one registry.

* :mod:`.base`: :class:`AirSpring`, the interface every car, rig and FMU connects;
* :mod:`.bag`: what the springs with the article's six design parameters share;
* :mod:`.gensys`, :mod:`.polytropic`: the built-in models (model.md sections 2 and 8);
* :mod:`.registry`: the one place a model's name is looked up (:func:`element`, :func:`register`).

The names below are importable from here; modules are imported on first use, so the
modules of the elements can import the cars they are composed into.
"""

from __future__ import annotations

from airspring.lazy import lazy_exports

#: Public names by the module that defines them.
_EXPORTS = {
    ".base": ("AirSpring", "SpringEquations", "checked_constants", "default_constants"),
    ".bag": ("BagAndReservoir", "coefficient_expressions", "coefficient_function"),
    ".gensys": ("Gensys",),
    ".polytropic": ("Polytropic",),
    ".controlled": ("Controlled", "Levelling"),
    ".registry": ("element", "element_class", "names", "register", "unregister"),
}

__all__ = [name for names in _EXPORTS.values() for name in names]


__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, known=lambda: list(globals()))
