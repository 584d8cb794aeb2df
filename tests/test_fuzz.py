"""Fuzz test of the command line's input handling: mutated problem files and CSVs.

Several hundred inputs derived from ``problems/paper.toml`` by a seeded random
generator: values replaced (zero, negative, huge, tiny, NaN, infinity, wrong
type), keys deleted or added, hostile road names, CSV roads and measured targets
whose files are mutated (bad encodings, missing or duplicated columns, NaN,
times that do not increase or do not cover the horizon, empty files), and the
TOML text itself cut short or corrupted. Each goes through the command line's
entry point (:func:`airspring.cli.identify.main`) in this process, with the
identification itself replaced by a stand-in that records the problem it was
given: the fuzzing is of everything before the solve, where every bad input
must be caught (the solve of a valid problem is tested elsewhere).

Every case must end in one of two ways: refused with exit 2, one line on stderr
that begins ``airspring.identify: error:``, no traceback and no output folder;
or accepted, handed to the run as a problem that passed validation. The counts
are printed (``pytest -s``) and asserted to include both outcomes.
"""

from __future__ import annotations

import copy
import math
import random
import re
import tomllib
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
PAPER = tomllib.loads((REPO / "problems" / "paper.toml").read_text(encoding="utf-8"))
SEED = 20261215
CASES = 360
SAFE_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_-]{0,63}")
RESERVED = {"overview", "result", "multistart", "starts"}


def _toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return '"' + value.encode("unicode_escape").decode("ascii").replace('"', '\\"') + '"'
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f'"{k}" = {_toml_value(v)}' for k, v in value.items()) + "}"
    raise TypeError(type(value))


def to_toml(document: dict) -> str:
    """A small TOML writer: top-level keys, tables (one level of sub-tables), arrays of tables."""
    lines = [f'"{k}" = {_toml_value(v)}' for k, v in document.items() if not isinstance(v, dict | list)
             or (isinstance(v, list) and not all(isinstance(i, dict) for i in v)) or (isinstance(v, list) and not v)]
    for key, value in document.items():
        if isinstance(value, dict):
            lines.append(f'["{key}"]')
            lines += [f'"{k}" = {_toml_value(v)}' for k, v in value.items() if not isinstance(v, dict)]
            for sub, table in value.items():
                if isinstance(table, dict):
                    lines.append(f'["{key}"."{sub}"]')
                    lines += [f'"{k}" = {_toml_value(v)}' for k, v in table.items()]
        elif isinstance(value, list) and value and all(isinstance(i, dict) for i in value):
            for table in value:
                lines.append(f'[["{key}"]]')
                lines += [f'"{k}" = {_toml_value(v)}' for k, v in table.items()]
    return "\n".join(lines) + "\n"


BAD_NUMBERS = [0, 0.0, -1.0, -1e-9, 1e-300, 1e300, 1e9, 1e-9, float("nan"), float("inf"), float("-inf"), 3, True,
               "12", "", [1.0], {"a": 1}]
BAD_NAMES = ["../../escaped", "a/b", "a\x00b", "x" * 300, "sine", "overview", "result", "multistart", "starts", "",
             " ", ".hidden", "CON", "naïve", "a b", "-dash", "ok_name"]


def _leaves(document: dict, prefix=()):
    for key, value in document.items():
        if isinstance(value, dict):
            yield from _leaves(value, prefix + (key,))
        elif isinstance(value, list) and value and all(isinstance(i, dict) for i in value):
            for index, item in enumerate(value):
                yield from _leaves(item, prefix + (key, index))
        else:
            yield prefix + (key,)


def _get_parent(document, path):
    node = document
    for part in path[:-1]:
        node = node[part]
    return node


CSV_TEXTS = {
    "good": "time,z\n" + "".join(f"{t / 100:.2f},{0.1 * math.sin(t / 10):.6f}\n" for t in range(0, 2101)),
    "short": "time,z\n0,0\n1,0.1\n2,0\n",
    "empty": "",
    "header_only": "time,z\n",
    "duplicate_header": "time,time\n0,0\n30,0\n",
    "nan": "time,z\n0,nan\n10,0\n30,0\n",
    "decreasing": "time,z\n0,0\n20,0\n10,0\n30,0\n",
    "words": "time,z\n0,zero\n30,0\n",
    "missing_column": "t,height\n0,0\n30,0\n",
    "ragged": "time,z\n0\n30,0,1\n",
    "zeros": "time,z\n" + "".join(f"{t},0\n" for t in range(0, 31)),
}
CSV_BYTES = {
    "latin1": "time,z\n0,0\n30,0\n# caf\xe9\n".encode("latin-1"),
    "binary": bytes(range(256)) * 4,
    "bom": "\ufefftime,z\n0,0\n30,0.01\n".encode(),
}


def _mutate(rng: random.Random, folder: Path, index: int) -> Path:
    """One mutated problem file (and its CSVs) in ``folder``; returns the problem's path."""
    document = copy.deepcopy(PAPER)
    kind = rng.choice(["value", "value", "delete", "add", "name", "csv_road", "target", "text", "kind", "several"])
    count = rng.randint(2, 4) if kind == "several" else 1
    for _ in range(count):
        leaves = list(_leaves(document))
        choice = kind if kind != "several" else rng.choice(["value", "delete", "add", "name"])
        if choice == "value" and leaves:
            path = rng.choice(leaves)
            _get_parent(document, path)[path[-1]] = copy.deepcopy(rng.choice(BAD_NUMBERS))
        elif choice == "delete" and leaves:
            path = rng.choice(leaves)
            del _get_parent(document, path)[path[-1]]
        elif choice == "add":
            table = rng.choice(["", "mesh", "solver", "design", "passive", "smoothing", "validation"])
            target = document if not table else document.setdefault(table, {})
            target[rng.choice(["colour", "intervals", "eps", "max_iter", "lower", "horizon"])] = rng.choice(BAD_NUMBERS)
        elif choice == "name":
            road = rng.choice(document["roads"] + document.get("checks", []))
            road["name"] = rng.choice(BAD_NAMES)
        elif choice == "kind":
            road = rng.choice(document["roads"])
            road["kind"] = rng.choice(["sine", "square", "triangle", "csv", "iso8608", "", "SINE"])
        elif choice == "csv_road":
            name = rng.choice(list(CSV_TEXTS) + list(CSV_BYTES))
            _write_csv(folder / f"road_{index}.csv", name)
            document["roads"].append({"kind": "csv", "name": f"measured{index}", "file": f"road_{index}.csv",
                                      "time_column": "time", "displacement_column": "z"})
        elif choice == "target":
            name = rng.choice(list(CSV_TEXTS) + list(CSV_BYTES))
            _write_csv(folder / f"target_{index}.csv", name)
            road = rng.choice(document["roads"])
            road.update({"target_file": f"target_{index}.csv", "target_time_column": "time", "target_column": "z"})
    text = to_toml(document)
    if kind == "text":
        cut = rng.randint(0, len(text))
        text = rng.choice([text[:cut], text[:cut] + "[[" + text[cut:], text.replace("=", "", 1),
                           text[:cut] + "\x00" + text[cut:], "x = " + "[" * 2000 + "]" * 2000 + "\n"])
    path = folder / f"problem_{index}.toml"
    path.write_text(text, encoding="utf-8", errors="surrogatepass")
    return path


def _write_csv(path: Path, name: str) -> None:
    if name in CSV_TEXTS:
        path.write_text(CSV_TEXTS[name], encoding="utf-8")
    else:
        path.write_bytes(CSV_BYTES[name])


@pytest.mark.slow
def test_every_mutated_input_is_refused_in_one_line_or_accepted(tmp_path, monkeypatch, capsys):
    import airspring.pipeline
    from airspring.cli.identify import main
    from airspring.problem.problem import Problem
    from airspring.problem.size import estimate_size, memory_limit

    accepted: list[Problem] = []

    def stand_in(problem, options=None, **_):
        accepted.append(problem)
        raise SystemExit(0)  # stops the command here: what follows is tested with real solves elsewhere

    monkeypatch.setattr(airspring.pipeline, "run", stand_in)
    rng = random.Random(SEED)
    outcomes = {"refused": 0, "accepted": 0}
    for index in range(CASES):
        path = _mutate(rng, tmp_path, index)
        out = tmp_path / f"out_{index}"
        before = len(accepted)
        try:
            code = main([str(path), "--out", str(out), "--quiet"])
        except SystemExit as stop:
            code = stop.code
        captured = capsys.readouterr()
        if len(accepted) > before:
            problem = accepted[-1]
            assert code == 0 and isinstance(problem, Problem)
            # what was accepted is safe to run: names that are safe, distinct file names, a size under the cap
            names = [case.name for case in problem.roads] + [road.name for road in problem.checks]
            assert all(SAFE_NAME.fullmatch(name) for name in names), names
            assert len({name.lower() for name in names}) == len(names), names
            assert not {name.lower() for name in names} & RESERVED, names
            assert estimate_size(problem).memory <= memory_limit(problem)[0]
            outcomes["accepted"] += 1
            continue
        lines = captured.err.strip().splitlines()
        case = f"case {index} ({path.name}): exit {code}, stderr {captured.err!r}"
        assert code == 2, case
        assert len(lines) == 1 and lines[0].startswith("airspring.identify: error:"), case
        assert "Traceback" not in captured.err, case
        assert not out.exists(), case
        outcomes["refused"] += 1
    print(f"fuzz: {CASES} cases (seed {SEED}): {outcomes['refused']} refused in one line with exit 2, "
          f"{outcomes['accepted']} accepted")
    assert outcomes["refused"] + outcomes["accepted"] == CASES >= 300
    assert outcomes["refused"] > CASES // 2 and outcomes["accepted"] > 0
