"""`bridgenav bench ingest`: ingest speed per log kind and pose accuracy/speed per estimator."""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any

from tasks.ingest.bench import bench_ingest
from tasks.poses.bench import bench_poses


def run_bench_ingest(data_root: Path, n_frames: int) -> dict[str, Any]:
    scenes = data_root / "sevenscenes-redkitchen"
    if not scenes.is_dir():
        raise FileNotFoundError(f"7-Scenes frames not found at {scenes} (set BRIDGENAV_DATA)")
    with tempfile.TemporaryDirectory(prefix="bridgenav-bench-") as tmp:
        ingest = bench_ingest(Path(tmp), data_root, n_frames=n_frames)
    return {"ingest": ingest, "poses": bench_poses(data_root)}
