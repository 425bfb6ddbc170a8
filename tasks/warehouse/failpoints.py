"""Named points where a process can be made to die abruptly, to prove that a run killed at any
of them leaves the warehouse consistent and that re-running it repairs what it left.

A failpoint does nothing unless the environment variable ``BRIDGENAV_FAILPOINT`` names it;
then the process sends itself SIGKILL: no ``finally`` blocks, no atexit handlers, no flushing,
exactly what an out-of-memory kill or a power cut does.  Names in use:

- ``stage:<stage>:computed``: a stage has computed its tables and written none of them;
- ``write:<table>:temp``: a partition's temporary file is complete, not yet renamed into place;
- ``write:<table>:renamed``: the new file is in place, the partition's old files not yet removed;
- ``merge:<table>:written``: an append-only partition's merged file is in place, the files it
  merged not yet removed.
"""

from __future__ import annotations

import os
import signal

ENV_VAR = "BRIDGENAV_FAILPOINT"


def failpoint(name: str) -> None:
    if os.environ.get(ENV_VAR) == name:
        os.kill(os.getpid(), signal.SIGKILL)
