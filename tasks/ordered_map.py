"""Apply a function to a stream in worker threads, results in input order, a bounded number of
items ahead: ``Executor.map`` takes its whole input at once, which for a stream of decoded
frames holds every frame of the log in memory."""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from typing import TypeVar

In = TypeVar("In")
Out = TypeVar("Out")


def ordered_map(
    fn: Callable[[In], Out], items: Iterable[In], threads: int = 2, ahead: int = 4
) -> Iterator[Out]:
    """fn(item) for each item, in order; at most ``threads + ahead`` items taken but not yet
    yielded."""
    with ThreadPoolExecutor(max_workers=threads) as pool:
        window: deque[Future[Out]] = deque()
        for item in items:
            window.append(pool.submit(fn, item))
            if len(window) > threads + ahead:
                yield window.popleft().result()
        while window:
            yield window.popleft().result()
