"""Task runners: threads on one machine, Prefect's Dask runner when scaling out."""

from __future__ import annotations

from typing import Any, Literal

RunnerKind = Literal["threads", "dask"]


def make_task_runner(
    kind: RunnerKind = "threads", dask_address: str | None = None, workers: int | None = None
) -> Any:
    """``threads``: a local pool (per-log work overlaps I/O and GIL-free numpy/OpenCV).

    ``dask``: prefect-dask's DaskTaskRunner, on an existing scheduler (``dask_address``) or, when
    none is given, a temporary local cluster with ``workers`` worker processes.
    """
    if kind == "threads":
        from prefect.task_runners import ThreadPoolTaskRunner

        return ThreadPoolTaskRunner(max_workers=workers or 2)
    if kind == "dask":
        from prefect_dask.task_runners import DaskTaskRunner

        if dask_address:
            return DaskTaskRunner(address=dask_address)
        return DaskTaskRunner(
            cluster_kwargs={
                "n_workers": workers or 2,
                "threads_per_worker": 1,
                "processes": True,
                "dashboard_address": None,
            }
        )
    raise ValueError(f"unknown runner {kind!r}: use 'threads' or 'dask'")
