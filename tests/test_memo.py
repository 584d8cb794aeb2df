"""The bounded per-process memo (airspring.memo.remembered) the caches of simulators, road
samples, ratio maps and reference runs share."""

from __future__ import annotations

from airspring.memo import remembered


def test_a_memo_keeps_its_last_entries_and_not_what_it_cannot_key():
    memo: dict = {}
    calls = []

    def compute(value):
        def run():
            calls.append(value)
            return value * 10
        return run

    assert remembered(memo, "a", compute(1), 2) == 10
    assert remembered(memo, "a", compute(99), 2) == 10  # kept: not computed again
    assert calls == [1]
    remembered(memo, "b", compute(2), 2)
    remembered(memo, "c", compute(3), 2)
    assert list(memo) == ["b", "c"]  # the oldest dropped beyond the size
    assert remembered(memo, "a", compute(4), 2) == 40 and calls == [1, 2, 3, 4]
    assert remembered(memo, None, compute(5), 2) == 50  # no key: computed, not kept
    assert remembered(memo, ([1],), compute(6), 2) == 60  # cannot be hashed: computed, not kept
    assert list(memo) == ["c", "a"] and calls == [1, 2, 3, 4, 5, 6]
