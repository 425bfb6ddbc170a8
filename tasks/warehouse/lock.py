"""One writer per warehouse: an advisory lock held for the life of the writing process."""

from __future__ import annotations

import fcntl
import os
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO

_HELD: dict[Path, IO[str]] = {}


class WarehouseBusy(RuntimeError):
    pass


def acquire_writer_lock(
    root: Path, wait: bool = True, poll_s: float = 2.0, timeout_s: float | None = None
) -> None:
    """Block (or refuse, with ``wait=False``) while another process writes to ``root``.

    The lock is released when the process exits, however it exits, so a killed run never
    leaves the warehouse locked.
    """
    root.mkdir(parents=True, exist_ok=True)
    path = (root / ".writer.lock").resolve()
    if path in _HELD:
        return
    fh = path.open("a+")
    started = time.monotonic()
    told = False
    while True:
        try:
            fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
            break
        except BlockingIOError:
            holder = _holder_name(fh)
            if not wait or (timeout_s is not None and time.monotonic() - started > timeout_s):
                fh.close()
                raise WarehouseBusy(f"warehouse {root} is being written by {holder}") from None
            if not told:
                print(f"waiting for {holder} to finish writing {root} ...", file=sys.stderr)
                told = True
            time.sleep(poll_s)
    fh.seek(0)
    fh.truncate()
    fh.write(f"pid {os.getpid()}")
    fh.flush()
    _HELD[path] = fh


def _holder_name(fh: IO[str], tries: int = 5, pause_s: float = 0.05) -> str:
    """The name the lock file gives its holder. A new holder empties the file and writes its name
    just after it takes the lock, so for a moment the file may be empty or still name a process
    that has exited (a killed run): it is read again, then given up for "another process"."""
    for attempt in range(tries):
        fh.seek(0)
        text = fh.read().strip()
        dead = text.startswith("pid ") and text[4:].isdigit() and not _alive(int(text[4:]))
        if text and not dead:
            return text
        if attempt < tries - 1:
            time.sleep(pause_s)
    return "another process"


def _alive(pid: int) -> bool:
    """Signal 0 checks existence; a process of another user refuses it but exists."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        pass
    return True


@contextmanager
def writer_lock(root: Path, wait: bool = True) -> Iterator[None]:
    """Hold the writer lock for a block (a served flow run), unless this process holds it
    already (the CLI takes it for the life of the command)."""
    path = (root / ".writer.lock").resolve()
    if path in _HELD:
        yield
        return
    acquire_writer_lock(root, wait=wait)
    try:
        yield
    finally:
        fh = _HELD.pop(path)
        fcntl.flock(fh.fileno(), fcntl.LOCK_UN)
        fh.close()
