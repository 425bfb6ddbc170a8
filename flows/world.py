"""Prefect flow `world`: generate the demo world (robot log, phone photos, ground truth)."""

from __future__ import annotations

from pathlib import Path

from prefect import flow, task

from tasks.world.config import CameraEffects
from tasks.world.generate import WorldSummary, generate_world


@task(name="generate-world")
def generate_world_task(
    out_dir: Path,
    seed: int,
    small: bool,
    assets: Path | None,
    formats: tuple[str, ...],
    odometry: bool,
    lidar: bool,
    effects: CameraEffects,
    progress: bool,
) -> WorldSummary:
    return generate_world(
        out_dir,
        seed=seed,
        small=small,
        assets=assets,
        formats=formats,
        odometry=odometry,
        lidar=lidar,
        effects=effects,
        progress=progress,
    )


@flow(name="world")
def world_flow(
    out_dir: Path,
    seed: int = 0,
    small: bool = False,
    assets: Path | None = None,
    formats: tuple[str, ...] = ("ros1",),
    odometry: bool = True,
    lidar: bool = True,
    effects: CameraEffects | None = None,
    progress: bool = True,
) -> WorldSummary:
    return generate_world_task(
        Path(out_dir),
        seed,
        small,
        assets,
        tuple(formats),
        odometry,
        lidar,
        effects or CameraEffects(),
        progress,
    )
