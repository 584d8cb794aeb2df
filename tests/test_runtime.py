"""The process settings of airspring's commands (airspring.runtime)."""

from __future__ import annotations

import subprocess
import sys

import pytest

from airspring import runtime


def test_a_users_blas_thread_count_is_kept(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "3")
    assert runtime.single_blas_thread() is False
    assert runtime.os.environ["OPENBLAS_NUM_THREADS"] == "3"


def test_one_blas_thread_when_unset(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("OPENBLAS_NUM_THREADS", raising=False)
    assert runtime.single_blas_thread() is True
    assert runtime.os.environ["OPENBLAS_NUM_THREADS"] == "1"


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="mallopt is glibc's")
def test_freed_memory_is_kept_in_a_fresh_process() -> None:
    """In its own process (the setting is global): glibc accepts both thresholds, and a large block
    freed and allocated again (64 MB: above glibc's largest dynamic mmap threshold, 32 MB) no longer
    page-faults in afresh."""
    code = (
        "import resource, numpy as np\n"
        "from airspring.runtime import keep_freed_memory\n"
        "def faults():\n"
        "    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt\n"
        "    for _ in range(20):\n"
        "        block = np.ones(8_000_000); del block\n"
        "    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before\n"
        "plain = faults()\n"
        "assert keep_freed_memory() is True\n"
        "faults()\n"  # the first allocation after the change still faults the heap in
        "kept = faults()\n"
        "print(plain, kept)\n"
        "assert kept < plain / 10, (plain, kept)\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True)
