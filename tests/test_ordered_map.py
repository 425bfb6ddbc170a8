"""ordered_map: results in input order, and a bounded number of items taken ahead."""

from __future__ import annotations

import time
from collections.abc import Iterator

from tasks.ordered_map import ordered_map


def test_results_come_in_input_order_however_long_each_takes() -> None:
    def slow_for_even(x: int) -> int:
        time.sleep(0.01 if x % 2 == 0 else 0.0)
        return x * x

    assert list(ordered_map(slow_for_even, range(20), threads=3)) == [x * x for x in range(20)]


def test_items_are_taken_only_a_few_ahead_of_the_consumer() -> None:
    taken: list[int] = []

    def stream() -> Iterator[int]:
        for i in range(100):
            taken.append(i)
            yield i

    results = ordered_map(lambda x: x, stream(), threads=2, ahead=3)
    assert next(results) == 0
    assert len(taken) <= 2 + 3 + 1
    assert list(results) == list(range(1, 100))
    assert len(taken) == 100
