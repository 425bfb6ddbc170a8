"""Prefect tasks: segment one log's frames (raw or deblurred) into object candidates.

A log's frames can also be segmented in chunks by separate tasks (``segment_chunk_task``, e.g.
on several Dask workers); ``segment_task(parts=...)`` then writes their rows as the one
partition the single task would have written, with the same fingerprint.
"""

from __future__ import annotations

from typing import Any

import pyarrow as pa
from prefect import task
from prefect.cache_policies import NO_CACHE

from tasks.frame_codec import in_frame_order
from tasks.logs.manifest import LogEntry
from tasks.segment.config import SegmentConfig
from tasks.segment.log import segment_log
from tasks.stage_specs import SEGMENT
from tasks.warehouse.location import WarehouseRoot
from tasks.warehouse.stages import StageKey, is_cached, run_stage, stage_fingerprint
from tasks.warehouse.store import read_partition


def deblurred_rgb(
    warehouse: WarehouseRoot, entry: LogEntry, deblur: str
) -> dict[int, bytes] | None:
    if deblur == "none":
        return None
    t = read_partition(
        warehouse, "deblurred", {"env_id": entry.env_id, "log_id": entry.log_id, "deblur": deblur}
    )
    return dict(zip(t["frame_idx"].to_pylist(), t["rgb"].to_pylist(), strict=True))


def _partition(entry: LogEntry, deblur: str) -> dict[str, str]:
    return {"env_id": entry.env_id, "log_id": entry.log_id, "deblur": deblur}


def _fingerprint(inputs: dict[str, str], config: SegmentConfig) -> str:
    return stage_fingerprint(SEGMENT, inputs, config.model_dump(mode="json"), None)


def segment_is_cached(
    warehouse: WarehouseRoot,
    entry: LogEntry,
    inputs: dict[str, str],
    deblur: str,
    params: dict[str, Any],
) -> bool:
    """Whether the log's segments already hold what these inputs and parameters make."""
    fp = _fingerprint(inputs, SegmentConfig(**params))
    return is_cached(warehouse, SEGMENT, [_partition(entry, deblur)], fp)


@task(name="segment-frames", cache_policy=NO_CACHE)
def segment_chunk_task(
    warehouse: WarehouseRoot,
    entry: LogEntry,
    inputs: dict[str, str],
    deblur: str,
    params: dict[str, Any],
    chunk: int,
    n_chunks: int,
) -> pa.Table:
    """Segments of the ``chunk``-th of ``n_chunks`` consecutive runs of the log's frames."""
    config = SegmentConfig(**params)
    values = _partition(entry, deblur)
    frames = in_frame_order(read_partition(warehouse, "frames", values))
    start = frames.num_rows * chunk // n_chunks
    stop = frames.num_rows * (chunk + 1) // n_chunks
    return _segment_frames(warehouse, entry, deblur, config, _fingerprint(inputs, config),
                           frames.slice(start, stop - start))


def _segment_frames(
    warehouse: WarehouseRoot,
    entry: LogEntry,
    deblur: str,
    config: SegmentConfig,
    fingerprint: str,
    frames: pa.Table,
    progress: bool = False,
) -> pa.Table:
    """Segments of some of the log's frames, with its poses and (deblurred) colour images."""
    values = _partition(entry, deblur)
    return segment_log(
        frames,
        read_partition(warehouse, "poses", values),
        config,
        fingerprint,
        deblur=deblur,
        rgb_override=deblurred_rgb(warehouse, entry, deblur),
        progress=progress,
    )


def _concat_chunks(parts: list[pa.Table]) -> pa.Table:
    """Chunks in frame order; an empty chunk's columns have no types, so it is left out."""
    rows = [p for p in parts if p.num_rows]
    return pa.concat_tables(rows) if rows else parts[0]


@task(name="segment-log", cache_policy=NO_CACHE)
def segment_task(
    warehouse: WarehouseRoot,
    entry: LogEntry,
    inputs: dict[str, str],
    deblur: str,
    params: dict[str, Any],
    force: bool,
    progress: bool,
    parts: list[pa.Table] | None = None,
) -> dict[str, Any]:
    """Segment the log, or with ``parts`` (every segment_chunk_task's rows) write those."""
    config = SegmentConfig(**params)
    values = _partition(entry, deblur)

    def compute(fp: str) -> tuple[dict[str, pa.Table], dict[str, Any]]:
        if parts is not None:
            table = _concat_chunks(parts)
            chunks = {"chunks": len(parts)}
        else:
            frames = read_partition(warehouse, "frames", values)
            table = _segment_frames(warehouse, entry, deblur, config, fp, frames, progress)
            chunks = {}
        return {"segments": table}, {
            "segments": int(sum(table["n_segments"].to_pylist())),
            **chunks,
        }

    outcome = run_stage(
        warehouse,
        SEGMENT,
        StageKey(entry.env_id, entry.robot_id, entry.log_id),
        inputs=inputs,
        params=config.model_dump(mode="json"),
        seed=None,
        compute=compute,
        force=force,
        partition=values,
    )
    return outcome.summary()
