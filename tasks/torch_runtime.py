"""Process-level torch setup shared by every stage that runs a network.

torch is imported only by the functions that use it: the command line calls tune_malloc() at
start-up and must not pay for importing torch on every command.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import random
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import torch

_M_TRIM_THRESHOLD = -1
_M_MMAP_MAX = -4
# mallopt takes a C int, so the "never trim" threshold is INT_MAX rather than 1e11.
_NEVER_TRIM = 2**31 - 1

_malloc_tuned = False


def tune_malloc() -> bool:
    """Keep freed activation buffers in the heap instead of returning them to the OS.

    glibc otherwise unmaps large buffers after every op, which made torch and kornia 2-3x slower
    on CPU. Returns whether the setting is in effect (False where libc has no mallopt).
    """
    global _malloc_tuned
    if _malloc_tuned:
        return True
    name = ctypes.util.find_library("c")
    if name is None:
        return False
    libc = ctypes.CDLL(name)
    mallopt = getattr(libc, "mallopt", None)
    if mallopt is None:
        return False
    mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    mallopt.restype = ctypes.c_int
    _malloc_tuned = bool(mallopt(_M_MMAP_MAX, 0)) and bool(mallopt(_M_TRIM_THRESHOLD, _NEVER_TRIM))
    return _malloc_tuned


def cpu_has_amx() -> bool:
    """Whether the CPU has AMX tiles, on which oneDNN runs bfloat16 convolutions natively."""
    import torch

    probe = getattr(torch.cpu, "_is_amx_tile_supported", None)
    return bool(probe()) if probe is not None else False


def device() -> torch.device:
    import torch

    return torch.device("cuda" if torch.cuda.is_available() else "cpu")


def seed_everything(seed: int) -> None:
    import torch

    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)
