"""Ingest throughput per log kind on 7-Scenes frames (``bridgenav bench ingest``)."""

from __future__ import annotations

import shutil
from pathlib import Path

from tasks.ingest.api import ingest_log
from tasks.ingest.models import IngestOptions, LogMeta
from tasks.logs.fixtures import sevenscenes_to_log

SEVENSCENES = "sevenscenes-redkitchen"
BENCH_META = LogMeta("bench", "bench", "bench")


def bench_ingest(
    workdir: Path, data_root: Path, n_frames: int = 300
) -> dict[str, dict[str, float]]:
    """Build each log kind from the first ``n_frames`` 7-Scenes frames under ``workdir`` and time
    ingesting it (the log is written first, so reading starts from the page cache)."""
    src = data_root / SEVENSCENES
    workdir.mkdir(parents=True, exist_ok=True)
    logs = {
        "ros1": ("ros1", False, "raw.bag"),
        "ros2": ("ros2", False, "raw_db3"),
        "mcap": ("mcap", False, "raw_mcap"),
        "ros1_compressed": ("ros1", True, "compressed.bag"),
    }
    results: dict[str, dict[str, float]] = {}
    options = IngestOptions(max_frames=n_frames)
    for kind, (fmt, compressed, name) in logs.items():
        out = workdir / name
        if out.is_dir():
            shutil.rmtree(out)
        out.unlink(missing_ok=True)
        sevenscenes_to_log(src, out, fmt, with_tf=True, n_frames=n_frames,  # type: ignore[arg-type]
                           compressed=compressed)
        results[kind] = _timed(out, options)
    results["7scenes"] = _timed(src, options)
    return results


def _timed(path: Path, options: IngestOptions) -> dict[str, float]:
    report = ingest_log(path, BENCH_META, options, fingerprint="bench").report
    return {"frames": report.n_frames, "wall_s": round(report.wall_s, 3),
            "frames_per_s": round(report.n_frames / report.wall_s, 1)}
