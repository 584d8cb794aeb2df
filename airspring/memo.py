"""Bounded per-process memos: what was built or computed once, kept for the next call.

Building a CasADi simulator, sampling an ISO 8608 road, mapping a function over
20,001 columns or simulating the passive references each cost tens of
milliseconds to a second, and a run asks for the same ones again (the helper
process builds ahead what it simulates later; a check simulates one road with
three cars). Each memo is a plain dict that keeps its last ``size`` entries.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable
from typing import Any, TypeVar

__all__ = ["remembered"]

T = TypeVar("T")


def remembered(memo: dict[Any, Any], key: Hashable | None, compute: Callable[[], T], size: int) -> T:
    """``memo[key]``, or ``compute()`` kept there, the oldest entries dropped beyond ``size``.

    A key of None, or one that cannot be hashed (a road with array fields), is not
    kept: ``compute()`` is returned as it is.
    """
    if key is None:
        return compute()
    try:
        if key in memo:
            return memo[key]
    except TypeError:
        return compute()
    value = memo[key] = compute()
    while len(memo) > size:
        try:
            memo.pop(next(iter(memo)), None)
        except (RuntimeError, StopIteration):  # another thread changed it meanwhile
            break
    return value


def number_key(values: Any) -> tuple:
    """A mapping of names to numbers as a hashable key for :func:`remembered`: its items sorted,
    the values as floats (a model's constants, say)."""
    return tuple(sorted((name, float(value)) for name, value in values.items()))
