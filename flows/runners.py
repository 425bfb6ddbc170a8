"""Which Prefect task runner executes a flow's submitted tasks: in-process or a Dask cluster.

``thread`` runs one task at a time in the flow's process (the pipeline's sequential default).
``dask`` submits every task to a Dask cluster through prefect-dask: an existing scheduler
(``address``) or a local cluster of ``workers`` single-threaded worker processes started for the
run (each stage already decodes and computes with two threads of its own).
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any, Literal, TypeVar
from urllib.parse import urlparse

from prefect import Flow
from prefect.logging import get_logger
from prefect.settings import PREFECT_API_URL, temporary_settings
from prefect.task_runners import TaskRunner, ThreadPoolTaskRunner
from prefect_dask.task_runners import DaskTaskRunner
from pydantic import BaseModel, ConfigDict, Field

from flows.prefect_server import own_server_url

LOOPBACK_HOSTS = frozenset({"127.0.0.1", "localhost", "::1"})
R = TypeVar("R")


class RunnerSpec(BaseModel):
    """A flow parameter (and CLI options) naming the task runner of the per-log stages."""

    model_config = ConfigDict(frozen=True)

    kind: Literal["thread", "dask"] = "thread"
    address: str | None = Field(
        default=None, description="Dask scheduler, e.g. tcp://host:8786; none: a local cluster"
    )
    workers: int = Field(default=2, ge=1, description="worker processes of a local cluster")

    @property
    def cluster_is_local(self) -> bool:
        """Whether every worker runs on this machine (and so reaches its 127.0.0.1)."""
        if self.kind != "dask":
            return True
        if not self.address:
            return True
        parsed = urlparse(self.address if "://" in self.address else f"tcp://{self.address}")
        return parsed.scheme == "inproc" or parsed.hostname in LOOPBACK_HOSTS


def build_task_runner(spec: RunnerSpec) -> TaskRunner[Any]:
    if spec.kind == "thread":
        return ThreadPoolTaskRunner(max_workers=1)
    if spec.address:
        return DaskTaskRunner(address=spec.address)
    return DaskTaskRunner(
        cluster_kwargs={
            "n_workers": spec.workers,
            "threads_per_worker": 1,
            "processes": True,
            "dashboard_address": None,
        }
    )


@contextmanager
def worker_prefect_api(spec: RunnerSpec) -> Iterator[None]:
    """Make the workers of a local cluster report to this process's Prefect API.

    Without a PREFECT_API_URL every process runs its own temporary Prefect server; a Dask worker
    would start one more on the warehouse's Prefect database.  For workers on this machine the
    flow's own temporary server is started first and its URL travels with the task context.
    Remote workers cannot reach it: they need PREFECT_API_URL of a shared Prefect server.
    """
    configured = PREFECT_API_URL.value()
    own = bool(configured) and configured == own_server_url()
    if spec.kind != "dask" or (configured and not own):
        yield  # the user's shared server: every worker reports to it
        return
    if not spec.cluster_is_local:
        get_logger(__name__).warning(
            "Dask scheduler %s is remote and PREFECT_API_URL is unset: each worker starts its"
            " own temporary Prefect server; set PREFECT_API_URL to a shared Prefect server",
            spec.address,
        )
        with temporary_settings(restore_defaults={PREFECT_API_URL}):
            yield  # this machine's 127.0.0.1 server is not theirs to reach
        return
    if own:
        yield  # the command's early server: local workers reach it
        return
    from prefect.server.api.server import SubprocessASGIServer

    server = SubprocessASGIServer()
    server.start()
    with temporary_settings(updates={PREFECT_API_URL: server.api_url}):
        yield


def call_with_runner(flow_obj: Flow[..., R], spec: RunnerSpec, **parameters: Any) -> R:
    """Call a flow with its tasks executed by the runner ``spec`` names."""
    runnable = flow_obj.with_options(task_runner=build_task_runner(spec))
    with worker_prefect_api(spec):
        result: R = runnable(**parameters)
    return result
