"""Training in several processes on one machine: how many, their process group, their launch.

A training step that should use several processes (one per GPU on a multi-GPU machine, or a
forced count, which runs on CPU with gloo) is re-launched under torch.distributed.run
(torchrun): the inputs go to a scratch folder, `python -m tasks.train.ddp_worker DIR` trains in
every process, rank 0 writes the result there and the caller reads it back.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import torch
import torch.distributed as dist

from tasks.train.config import TrainConfig
from tasks.train.data import TrainData
from tasks.train.handoff import load_result, save_inputs
from tasks.train.result import TrainResult

WORKER_MODULE = "tasks.train.ddp_worker"
# The folder holding the `tasks` package: workers import the same code as their launcher.
SOURCE_ROOT = Path(__file__).resolve().parents[2]


@dataclass(frozen=True)
class Rank:
    rank: int
    world_size: int
    local_rank: int


def torchrun_rank() -> Rank | None:
    """This process's place in a torchrun launch (RANK, WORLD_SIZE, LOCAL_RANK), or None."""
    env = os.environ
    if "RANK" not in env or "WORLD_SIZE" not in env:
        return None
    return Rank(int(env["RANK"]), int(env["WORLD_SIZE"]), int(env.get("LOCAL_RANK", "0")))


def active_rank() -> Rank | None:
    """This process's rank in an initialised process group of more than one process."""
    if not (dist.is_available() and dist.is_initialized()) or dist.get_world_size() == 1:
        return None
    local = torchrun_rank()
    return Rank(dist.get_rank(), dist.get_world_size(), local.local_rank if local else 0)


def uses_cuda(device: str) -> bool:
    return device != "cpu" and torch.cuda.is_available()


def process_count(requested: int | None, device: str) -> int:
    """`requested`, else one process per GPU when there are several, else 1. A torchrun worker
    never launches again: in it the default is 1."""
    gpus = torch.cuda.device_count() if uses_cuda(device) else 0
    if requested is not None:
        if requested < 1:
            raise ValueError(f"training processes must be at least 1, not {requested}")
        if gpus and requested > gpus:
            raise ValueError(f"{requested} training processes but {gpus} GPUs (one each)")
        return requested
    if torchrun_rank() is not None:
        return 1
    return gpus if gpus > 1 else 1


@contextmanager
def process_group(rank: Rank, device: str) -> Iterator[str]:
    """nccl with one GPU per process (LOCAL_RANK) when training on CUDA, else gloo; rendezvous
    from torchrun's environment. Yields the backend."""
    backend = "nccl" if uses_cuda(device) else "gloo"
    if backend == "nccl":
        torch.cuda.set_device(rank.local_rank)
    dist.init_process_group(backend, rank=rank.rank, world_size=rank.world_size)
    try:
        yield backend
    finally:
        dist.destroy_process_group()


def torchrun_command(nproc: int, workdir: Path) -> list[str]:
    return [
        sys.executable,
        "-m",
        "torch.distributed.run",
        "--standalone",
        f"--nproc-per-node={nproc}",
        "-m",
        WORKER_MODULE,
        str(workdir),
    ]


def train_with_torchrun(
    data: TrainData, config: TrainConfig, nproc: int, scratch: Path, progress: bool = False
) -> TrainResult:
    """train_encoder in `nproc` DDP processes; the inputs and result pass through a temporary
    folder under `scratch`, removed afterwards."""
    scratch.mkdir(parents=True, exist_ok=True)
    workdir = Path(tempfile.mkdtemp(prefix="train-", dir=scratch))
    try:
        save_inputs(workdir, data, config, progress)
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join(
            p for p in (str(SOURCE_ROOT), env.get("PYTHONPATH")) if p
        )
        done = subprocess.run(torchrun_command(nproc, workdir), env=env, check=False)
        if done.returncode != 0:
            raise RuntimeError(
                f"training in {nproc} torchrun processes failed (exit {done.returncode}); "
                "the workers' errors are printed above"
            )
        return load_result(workdir)
    finally:
        shutil.rmtree(workdir, ignore_errors=True)
