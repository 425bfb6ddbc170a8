"""Thread pool for image decode/encode: OpenCV releases the GIL, so two threads use both cores."""

from __future__ import annotations

import os
import threading
from collections.abc import Callable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from contextlib import contextmanager
from types import TracebackType
from typing import TypeVar

import cv2

T = TypeVar("T")


@contextmanager
def single_threaded_opencv() -> Iterator[None]:
    """Parallelism comes from the pool; OpenCV's own threads would only oversubscribe."""
    before = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        yield
    finally:
        cv2.setNumThreads(before)


class EncodePool:
    """A thread pool that blocks submitters beyond ``max_pending`` jobs, bounding the memory
    held by raw images waiting to be encoded."""

    def __init__(self, workers: int | None = None, max_pending: int = 16) -> None:
        self._pool = ThreadPoolExecutor(max_workers=workers or os.cpu_count() or 1)
        self._slots = threading.BoundedSemaphore(max_pending)

    def __enter__(self) -> EncodePool:
        return self

    def __exit__(
        self, et: type[BaseException] | None, ev: BaseException | None, tb: TracebackType | None
    ) -> None:
        self._pool.shutdown(wait=True, cancel_futures=et is not None)

    def submit(self, fn: Callable[[], T]) -> Future[T]:
        self._slots.acquire()
        future = self._pool.submit(fn)
        future.add_done_callback(lambda _: self._slots.release())
        return future
