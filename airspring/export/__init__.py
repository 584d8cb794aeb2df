"""Exported CasADi functions: build them (:mod:`.functions`), write and load them (:mod:`.files`).

``python -m airspring.export`` (or ``airspring export``) writes them for a problem;
the full car's model functions (:mod:`.full_car`) go into the ``full_car/`` group. A full-car
problem's export holds its simulators (:mod:`.full_car_simulators`) and its identification
(:mod:`.full_car_identification`) at the top level.
"""

from airspring.export.files import (
    C_BASENAME,
    FULL_CAR_GROUP,
    MANIFEST_NAME,
    ExportError,
    export,
    load_export,
    load_function,
    read_manifest,
)

__all__ = ["C_BASENAME", "FULL_CAR_GROUP", "MANIFEST_NAME", "ExportError", "export", "load_export", "load_function", "read_manifest"]
