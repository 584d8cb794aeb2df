"""The ``airspring`` command: ``airspring identify``, ``airspring export``, ...

Each subcommand is a module of this package with a ``main(argv)`` that parses
the arguments, calls the library and prints; ``python -m airspring.identify``
and ``python -m airspring.export`` run the same ``main`` functions.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

__all__ = ["main", "SUBCOMMANDS"]

#: Subcommand -> (module, one line of help).
SUBCOMMANDS = {
    "identify": ("airspring.cli.identify", "identify the air-spring design of a problem (default: the article's case)"),
    "export": ("airspring.cli.export", "write the models, simulators and the identification as CasADi functions "
               "(and FMI 2.0 FMUs with --fmu)"),
    "map": ("airspring.cli.map", "map where the air cars' body transmissibility stays within 1 dB of the passive car's"),
    "report": ("airspring.cli.report", "write a finished run's report.html again from its result.json and CSVs"),
    "models": ("airspring.cli.models", "list the air-spring elements: built in, and those of installed packages"),
}

EXIT_BAD_INPUT = 2


def _usage() -> str:
    lines = ["usage: airspring COMMAND [ARGUMENTS]  (airspring COMMAND --help for its options)", "", "commands:"]
    lines += [f"  {name:10s} {text}" for name, (_, text) in SUBCOMMANDS.items()]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``airspring COMMAND ...``; returns the exit code."""
    import importlib

    arguments = list(sys.argv[1:] if argv is None else argv)
    if not arguments or arguments[0] in ("-h", "--help"):
        print(_usage())
        return 0 if arguments else EXIT_BAD_INPUT
    command, rest = arguments[0], arguments[1:]
    if command not in SUBCOMMANDS:
        print(f"airspring: error: unknown command {command!r}; commands: {', '.join(SUBCOMMANDS)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    module = importlib.import_module(SUBCOMMANDS[command][0])
    return module.main(rest, prog=f"airspring {command}")
