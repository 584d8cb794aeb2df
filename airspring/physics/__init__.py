"""The physics: smooth stand-ins, the model object, the cars and their linearisation.

The cars, one module each: :mod:`.quarter_car` (passive, model.md section 1),
:mod:`.gensys` (the GENSYS air spring, section 2) and :mod:`.polytropic` (the
polytropic two-volume air spring, section 8), and :mod:`.full_car` (the seven
degrees of freedom car of Table 2, section 9). Their builders are importable
from here; names are imported on first use.
"""

from __future__ import annotations

import importlib
from typing import Any

#: The builders and helpers by name -> the module that defines them.
_EXPORTS = {
    "build_passive_quarter_car": "airspring.physics.quarter_car",
    "build_air_quarter_car": "airspring.physics.gensys",
    "build_polytropic_quarter_car": "airspring.physics.polytropic",
    "force_element": "airspring.physics.polytropic",
    "simulate_polytropic": "airspring.physics.polytropic",
    "smallest_bag_volume_ratio": "airspring.physics.polytropic",
    "check_volumes": "airspring.physics.polytropic",
    "build_full_car": "airspring.physics.full_car",
    "passive_modes": "airspring.physics.full_car",
}

__all__ = list(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'airspring.physics' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *_EXPORTS])
