"""Flow ``run``: logs from raw to crops (ingest, poses, deblur, segment, map, crops).

The flows ``deblur``, ``segment``, ``map`` and ``crops`` are this flow stopped after that stage
(``until``): the stages before it run only where their outputs are not current, and none after it
runs, so one stage can be re-run on its own after a change of its parameters.

Every per-log stage is submitted to the flow's task runner, so with a parallel runner (see
flows/runners.py) independent logs run at the same time: ingest and poses, deblur and segment
(optionally in frame chunks), then each environment's map once its logs are segmented, then the
crops of each log.  A stage is submitted once the fingerprints it is keyed on are known; the
upstream futures are also passed as ``wait_for`` so Prefect records the dependency.  The default
runner executes one task at a time, which gives the same tables as calling the stages in turn.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from prefect import flow
from prefect.futures import PrefectFuture
from prefect.task_runners import ThreadPoolTaskRunner

from tasks.crops.task import crops_task
from tasks.deblur.task import deblur_task, train_deblur_task
from tasks.ingest.task import ingest_task
from tasks.logs.manifest import LogEntry
from tasks.mapping.task import map_task
from tasks.poses.task import poses_task
from tasks.segment.task import segment_chunk_task, segment_is_cached, segment_task
from tasks.stage_specs import PIPELINE_ORDER
from tasks.warehouse.catalog import refresh_catalog
from tasks.warehouse.location import WarehouseRoot

Summary = dict[str, Any]
Future = PrefectFuture[Summary]


def forced(stage: str, force_from: str | None) -> bool:
    """`--force STAGE` recomputes that stage and everything after it."""
    if force_from is None:
        return False
    if force_from not in PIPELINE_ORDER:
        raise ValueError(f"unknown stage {force_from!r}; stages: {', '.join(PIPELINE_ORDER)}")
    return PIPELINE_ORDER.index(stage) >= PIPELINE_ORDER.index(force_from)


@dataclass(frozen=True)
class _Run:
    """What every stage submission of one flow run shares."""

    warehouse: WarehouseRoot
    deblur: str
    pose_params: dict[str, Any]
    segment_params: dict[str, Any]
    map_params: dict[str, Any]
    crop_params: dict[str, Any]
    force_from: str | None
    seed: int
    progress: bool
    segment_chunks: int
    until: str | None = None

    def force(self, stage: str) -> bool:
        return forced(stage, self.force_from)

    def stops_after(self, stage: str) -> bool:
        return self.until == stage


#: The stages a flow can stop after (ingest and poses are the ``ingest`` flow).
STEP_STAGES = PIPELINE_ORDER[PIPELINE_ORDER.index("deblur") :]


def check_until(until: str | None, deblur: str) -> None:
    """A clear error for a stage the run cannot stop after."""
    if until is None:
        return
    if until not in STEP_STAGES:
        raise ValueError(f"cannot stop after stage {until!r}; stages: {', '.join(STEP_STAGES)}")
    if until == "deblur" and deblur == "none":
        raise ValueError("deblur 'none' has no deblur stage to run; choose classical or learned")


@flow(name="run", task_runner=ThreadPoolTaskRunner(max_workers=1))
def run_flow(
    warehouse: WarehouseRoot,
    logs: list[LogEntry],
    options: dict[str, Any] | None = None,
    pose_method: str = "auto",
    deblur: str = "none",
    pose_params: dict[str, Any] | None = None,
    segment_params: dict[str, Any] | None = None,
    map_params: dict[str, Any] | None = None,
    crop_params: dict[str, Any] | None = None,
    force_from: str | None = None,
    seed: int = 0,
    progress: bool = True,
    segment_chunks: int = 1,
    until: str | None = None,
) -> dict[str, Any]:
    """``segment_chunks`` > 1 splits each log's frames into that many segmentation tasks;
    ``until`` names the stage to stop after (see the module docstring)."""
    if segment_chunks < 1:
        raise ValueError(f"segment_chunks must be at least 1, got {segment_chunks}")
    check_until(until, deblur)
    run = _Run(
        warehouse,
        deblur,
        pose_params or {},
        segment_params or {},
        map_params or {},
        crop_params or {},
        force_from,
        seed,
        progress,
        segment_chunks,
        until,
    )
    try:
        return _run(run, logs, options or {}, pose_method)
    finally:
        refresh_catalog(warehouse)


def _run(run: _Run, logs: list[LogEntry], options: dict[str, Any], pose_method: str) -> Summary:
    ingested = {
        e.log_id: ingest_task.submit(run.warehouse, e, options, run.force("ingest"), run.progress)
        for e in logs
    }
    posed = {
        e.log_id: poses_task.submit(
            run.warehouse,
            e,
            ingested[e.log_id].result()["fingerprint"],
            pose_method,
            run.force("poses"),
            run.progress,
            run.pose_params,
            return_state=False,
            wait_for=[ingested[e.log_id]],
        )
        for e in logs
    }
    envs = {env: [e for e in logs if e.env_id == env] for env in sorted({e.env_id for e in logs})}
    models = {env: _deblur_model(run, env, env_logs, ingested) for env, env_logs in envs.items()}
    deblurred = {e.log_id: _deblur(run, e, ingested[e.log_id], models[e.env_id]) for e in logs}
    stages: dict[str, dict[str, Future | None]] = {
        e.log_id: {"ingest": ingested[e.log_id], "poses": posed[e.log_id],
                   "deblur": deblurred[e.log_id]}
        for e in logs
    }
    if run.stops_after("deblur"):
        return _summary(stages, models, {})
    inputs: dict[str, dict[str, str]] = {}
    segmented: dict[str, Future] = {}
    for e in logs:
        inputs[e.log_id] = {
            "frames": ingested[e.log_id].result()["fingerprint"],
            "poses": posed[e.log_id].result()["fingerprint"],
        }
        waits: list[Future] = [posed[e.log_id]]
        if (deblur_future := deblurred[e.log_id]) is not None:
            inputs[e.log_id]["deblurred"] = deblur_future.result()["fingerprint"]
            waits.append(deblur_future)
        segmented[e.log_id] = stages[e.log_id]["segment"] = _segment(
            run, e, inputs[e.log_id], waits
        )
    if run.stops_after("segment"):
        return _summary(stages, models, {})
    built = {env: _map(run, env, env_logs, inputs, segmented) for env, env_logs in envs.items()}
    if not run.stops_after("map"):
        for e in logs:
            stages[e.log_id]["crops"] = crops_task.submit(
                run.warehouse,
                e,
                {**inputs[e.log_id], "map": built[e.env_id].result()["fingerprint"]},
                run.deblur,
                built[e.env_id].result()["map_version"],
                run.map_params,
                run.crop_params,
                run.force("crops"),
                run.progress,
                return_state=False,
                wait_for=[built[e.env_id]],
            )
    return _summary(stages, models, built)


def _summary(
    stages: dict[str, dict[str, Future | None]],
    models: dict[str, PrefectFuture[str] | None],
    built: dict[str, Future],
) -> Summary:
    """Each log's stage results, and each environment's map where the run built one."""
    per_log = {
        log: {s: f.result() for s, f in by_stage.items() if f is not None}
        for log, by_stage in stages.items()
    }
    maps = {
        env: {
            "deblur_model": model.result() if (model := models[env]) else None,
            **future.result(),
        }
        for env, future in built.items()
    }
    return {"logs": per_log, "maps": maps}


def _deblur_model(
    run: _Run, env_id: str, logs: list[LogEntry], ingested: dict[str, Future]
) -> PrefectFuture[str] | None:
    """The environment's learned deblur model version (trained unless registered), if used."""
    if run.deblur != "learned":
        return None
    fps = {e.log_id: ingested[e.log_id].result()["fingerprint"] for e in logs}
    return train_deblur_task.submit(
        run.warehouse,
        env_id,
        logs,
        fps,
        run.seed,
        run.progress,
        return_state=False,
        wait_for=[ingested[e.log_id] for e in logs],
    )


def _deblur(
    run: _Run, entry: LogEntry, ingested: Future, model: PrefectFuture[str] | None
) -> Future | None:
    if run.deblur == "none":
        return None
    return deblur_task.submit(
        run.warehouse,
        entry,
        ingested.result()["fingerprint"],
        run.deblur,
        model.result() if model is not None else None,
        run.force("deblur"),
        run.progress,
        return_state=False,
        wait_for=[ingested] if model is None else [ingested, model],
    )


def _segment(run: _Run, entry: LogEntry, inputs: dict[str, str], waits: list[Future]) -> Future:
    """One task per log, or (when not cached) chunk tasks whose rows one task then writes."""
    force = run.force("segment")
    fan_out = run.segment_chunks > 1 and (
        force or not segment_is_cached(run.warehouse, entry, inputs, run.deblur, run.segment_params)
    )
    parts = None
    if fan_out:
        # Futures as a parameter: Prefect hands segment_task each chunk's table.
        parts = [
            segment_chunk_task.submit(
                run.warehouse,
                entry,
                inputs,
                run.deblur,
                run.segment_params,
                chunk,
                run.segment_chunks,
                return_state=False,
                wait_for=waits,
            )
            for chunk in range(run.segment_chunks)
        ]
    return segment_task.submit(
        run.warehouse,
        entry,
        inputs,
        run.deblur,
        run.segment_params,
        force,
        run.progress,
        parts,
        return_state=False,
        wait_for=waits,
    )


def _map(
    run: _Run,
    env_id: str,
    logs: list[LogEntry],
    inputs: dict[str, dict[str, str]],
    segmented: dict[str, Future],
) -> Future:
    map_inputs = {
        e.log_id: segmented[e.log_id].result()["fingerprint"] + ":" + inputs[e.log_id]["poses"]
        for e in logs
    }
    return map_task.submit(
        run.warehouse,
        env_id,
        logs,
        map_inputs,
        run.deblur,
        run.map_params,
        run.force("map"),
        run.progress,
        return_state=False,
        wait_for=[segmented[e.log_id] for e in logs],
    )
