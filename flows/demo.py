"""Flow ``demo``: the built-in demo world (generated once), then the nightly flow on it."""

from __future__ import annotations

import json
import os
import shutil
import uuid
from pathlib import Path
from typing import Any

from prefect import flow, task
from prefect.cache_policies import NO_CACHE

from flows.nightly import nightly_flow
from tasks.evaluate.summary import results_markdown, results_rows
from tasks.warehouse.fingerprint import fingerprint_bytes
from tasks.warehouse.location import WarehouseRoot, state_dir
from tasks.world.generate import generate_world, is_current_world

DEMO_ROBOT = "demo-robot"


def world_dir_for(warehouse: WarehouseRoot, seed: int, small: bool) -> Path:
    """The generated world's folder: on this machine, in the warehouse's state folder (the
    warehouse itself when it is local), since logs and photos are read from disk."""
    return state_dir(warehouse) / "demo" / f"world-seed{seed}{'-small' if small else ''}"


def demo_env_id(world: Path) -> str:
    """The environment a generated world's tables belong to, one per world: photos accumulate
    per environment and object names repeat across worlds, so two seeds, or a world and its
    regeneration under new settings, sharing one environment would mix their photos."""
    world_id = fingerprint_bytes((world / "world.json").read_bytes())[:8]
    return f"demo-{world.name.removeprefix('world-')}-{world_id}"


@task(name="demo-world", cache_policy=NO_CACHE)
def ensure_world(
    out: Path, seed: int, small: bool, assets: Path | None, progress: bool
) -> dict[str, Any]:
    """Generate the world unless a complete, current one with this seed is there (written
    aside, then renamed into place, so a killed generation leaves nothing half-made)."""
    marker = out / "world.json"
    if marker.is_file() and is_current_world(json.loads(marker.read_text()), seed, small):
        return {"world": str(out), "cached": True}
    tmp = out.with_name(f".{out.name}.{uuid.uuid4().hex}.tmp")
    try:
        generate_world(tmp, seed=seed, small=small, assets=assets, progress=progress)
        if out.exists():
            shutil.rmtree(out)
        os.replace(tmp, out)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return {"world": str(out), "cached": False}


@flow(name="demo")
def demo_flow(
    warehouse: WarehouseRoot,
    seed: int = 0,
    small: bool = False,
    assets: Path | None = None,
    sift_keypoints: int = 300,
    progress: bool = True,
) -> dict[str, Any]:
    world = world_dir_for(warehouse, seed, small)
    world.parent.mkdir(parents=True, exist_ok=True)
    made = ensure_world(world, seed, small, assets, progress)
    env_id = demo_env_id(world)
    nightly = nightly_flow(
        warehouse=warehouse,
        logs_dir=world,
        photos_dir=world / "photos",
        ground_truth=world,
        robot_id=DEMO_ROBOT,
        env_id=env_id,
        train_methods=("crossia",),
        shots=5,
        evaluate_methods=("sift", "pretrained", "crossia"),
        sift_keypoints=sift_keypoints,
        seed=seed,
        progress=progress,
    )
    env = nightly["envs"][env_id]
    if "evaluations" not in env:  # e.g. the small world's map links no photographed object
        return {"world": made, "report": None, "wall_s": nightly["wall_s"], "results": [],
                "table": f"no results: {env.get('skipped', 'nothing was evaluated')}"}
    rows = results_rows(warehouse, env_id, [e["run_id"] for e in env["evaluations"]])
    return {
        "world": made,
        "report": env["report"],
        "wall_s": nightly["wall_s"],
        "results": rows,
        "table": results_markdown(rows),
    }
