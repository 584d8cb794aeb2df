"""``airspring models``: the air-spring elements this installation knows, and what each one is.

Lists the built-in elements and those of installed packages (entry points of
``airspring.elements``, docs/extending.md): name, one line, source, design
parameters with their units and default boxes, internal states.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence

from airspring.physics.springs.registry import all_names, element_class
from airspring.registry import quantity

__all__ = ["main", "models_text", "models_table"]


def models_table() -> str:
    """One row per registered element: name, design parameters, internal states, source."""
    rows = [("model", "design parameters", "internal states", "source")]
    for name in all_names():
        cls = element_class(name)
        rows.append((name, ", ".join(cls.design_parameters), ", ".join(cls.states) or "none", cls.source))
    widths = [max(len(row[i]) for row in rows) for i in range(3)]
    lines = [" | ".join(cell.ljust(widths[i]) if i < 3 else cell for i, cell in enumerate(row)) for row in rows]
    lines.insert(1, "-+-".join("-" * w for w in widths) + "-+-" + "-" * 6)
    return "\n".join(lines)


def models_text() -> str:
    """The table (:func:`models_table`), then one paragraph per registered element."""
    blocks = [models_table()]
    for name in all_names():
        cls = element_class(name)
        lines = [f"{name}: {cls.title}", f"  source: {cls.source}"]
        for parameter in cls.design_parameters:
            item = quantity(parameter)
            box = f" [{item.box[0]:g}, {item.box[1]:g}]" if item.box else ""
            lines.append(f"  design {parameter} ({item.symbol or '-'}, {item.unit}){box}: {item.description}")
        lines.append(f"  states: {', '.join(cls.states) or 'none'}")
        blocks.append("\n".join(lines))
    return "\n\n".join(blocks)


def main(argv: Sequence[str] | None = None, *, prog: str = "airspring models") -> int:
    """Print :func:`models_text`; returns the exit code."""
    argparse.ArgumentParser(prog=prog, description=__doc__.splitlines()[0]).parse_args(argv)
    print(models_text())
    return 0
