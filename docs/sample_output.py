"""The README's sample output, generated from a real run of the article's case.

    python docs/sample_output.py            # run the article's case, rewrite the README's sample
    python docs/sample_output.py --check    # run it, exit 1 if the README's sample differs

The sample is what ``python -m airspring.identify --quiet`` prints, less the
line naming the output folder (it changes with every run). The timing line is
kept, as measured, but not compared by ``--check`` or by the test that keeps the
README honest (``tests/test_cli.py::test_default_run``): seconds differ from
machine to machine, the numbers of the fit do not.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
START = "<!-- sample output: written by docs/sample_output.py from a real run; do not edit by hand -->"
END = "<!-- end of sample output -->"


def sample(stdout: str) -> str:
    """The printed run as the README shows it: every line but the output folder's."""
    lines = [line.rstrip() for line in stdout.strip().splitlines() if not line.startswith("outputs: ")]
    return "\n".join(lines)


def comparable(text: str) -> list[str]:
    """The lines that must agree between a run and the README: all but the timing."""
    return [line for line in text.strip().splitlines() if not line.startswith("timing: ")]


def readme_sample(readme: str) -> str:
    """The sample block of the README's text (between the markers, inside the code fence)."""
    if START not in readme or END not in readme:
        raise ValueError(f"{README}: the sample-output markers are missing ({START!r} ... {END!r})")
    block = readme.split(START, 1)[1].split(END, 1)[0].strip()
    if not (block.startswith("```") and block.endswith("```")):
        raise ValueError(f"{README}: the sample output must be one fenced code block between the markers")
    return block.split("\n", 1)[1].rsplit("```", 1)[0].strip()


def with_sample(readme: str, text: str) -> str:
    """The README's text with its sample block replaced by ``text``."""
    before, rest = readme.split(START, 1)
    after = rest.split(END, 1)[1]
    return f"{before}{START}\n```\n{text}\n```\n{END}{after}"


def run_article_case() -> str:
    """``python -m airspring.identify --quiet`` into a temporary folder; its standard output."""
    with tempfile.TemporaryDirectory() as folder:
        completed = subprocess.run([sys.executable, "-m", "airspring.identify", "--quiet", "--out", folder],
                                   capture_output=True, text=True, check=False)
    if completed.returncode != 0:
        raise SystemExit(f"the article's case failed (exit {completed.returncode}):\n{completed.stderr}")
    return completed.stdout


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="compare, do not write; exit 1 if they differ")
    arguments = parser.parse_args()
    text = sample(run_article_case())
    readme = README.read_text(encoding="utf-8")
    if arguments.check:
        if comparable(readme_sample(readme)) != comparable(text):
            print("README.md's sample output differs from the run:\n" + text, file=sys.stderr)
            return 1
        print("README.md's sample output agrees with the run")
        return 0
    README.write_text(with_sample(readme, text), encoding="utf-8")
    print(f"wrote the sample output into {README}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
