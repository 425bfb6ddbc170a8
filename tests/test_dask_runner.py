"""`bridgenav run` on a local two-worker Dask cluster: the same tables as the default runner."""

from __future__ import annotations

from pathlib import Path

import dask.config
import pyarrow as pa
import pytest
import yaml
from conftest import require_data
from dask.utils import key_split
from distributed import Client, LocalCluster, get_task_stream

from flows.run import run_flow
from flows.runners import RunnerSpec, build_task_runner, call_with_runner
from tasks.logs.fixtures import DEFAULT_START_NS, sevenscenes_to_log
from tasks.logs.manifest import LogEntry
from tasks.warehouse.store import read_table

PER_LOG = ("ingest", "poses", "segment", "crops")
#: Table -> columns that order its rows uniquely.
TABLES = {
    "frames": ["log_id", "frame_idx"],
    "poses": ["log_id", "frame_idx"],
    "segments": ["log_id", "frame_idx"],
    "instances": ["instance_id"],
    "crops": ["log_id", "frame_idx", "instance_id"],
}


@pytest.fixture(scope="module")
def two_logs(tmp_path_factory: pytest.TempPathFactory) -> list[LogEntry]:
    src = require_data("sevenscenes-redkitchen")
    out = tmp_path_factory.mktemp("logs")
    a = sevenscenes_to_log(src, out / "a.bag", "ros1", with_tf=True, n_frames=16, compressed=True)
    b = sevenscenes_to_log(
        src,
        out / "b.bag",
        "ros1",
        with_tf=True,
        n_frames=20,
        compressed=True,
        start_ns=DEFAULT_START_NS + 3_600_000_000_000,
    )
    return [
        LogEntry(a, "robot1", "kitchen", "morning"),
        LogEntry(b, "robot2", "kitchen", "evening"),
    ]


def _fingerprints(summary: dict[str, object]) -> dict[str, str]:
    logs = summary["logs"]
    maps = summary["maps"]
    assert isinstance(logs, dict) and isinstance(maps, dict)
    out = {
        f"{log}.{s}": str(stages[s]["fingerprint"]) for log, stages in logs.items() for s in PER_LOG
    }
    out.update({f"map.{env}": str(m["map_version"]) for env, m in maps.items()})
    return out


def _table(root: Path, name: str) -> pa.Table:
    return read_table(root, name).sort_by([(c, "ascending") for c in TABLES[name]])


def test_runner_spec_builds_the_task_runner_it_names() -> None:
    assert type(build_task_runner(RunnerSpec())).__name__ == "ThreadPoolTaskRunner"
    remote = build_task_runner(RunnerSpec(kind="dask", address="tcp://dask-scheduler:8786"))
    assert getattr(remote, "address", None) == "tcp://dask-scheduler:8786"
    local = build_task_runner(RunnerSpec(kind="dask", workers=3))
    assert getattr(local, "cluster_kwargs", {})["n_workers"] == 3
    assert RunnerSpec(kind="dask", address="tcp://127.0.0.1:8786").cluster_is_local
    assert RunnerSpec(kind="dask", address="localhost:8786").cluster_is_local
    assert not RunnerSpec(kind="dask", address="tcp://dask-scheduler:8786").cluster_is_local


def test_two_worker_cluster_runs_the_stages_and_writes_the_default_runners_tables(
    two_logs: list[LogEntry], tmp_path: Path
) -> None:
    sequential = run_flow(warehouse=tmp_path / "thread", logs=two_logs, progress=False)

    with (
        LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
        ) as cluster,
        Client(cluster) as client,
    ):
        workers = set(client.scheduler_info()["workers"])
        with get_task_stream(client) as stream:
            parallel = call_with_runner(
                run_flow,
                RunnerSpec(kind="dask", address=cluster.scheduler_address),
                warehouse=tmp_path / "dask",
                logs=two_logs,
                progress=False,
                segment_chunks=2,
            )
        ran = [(key_split(r["key"]), r["worker"]) for r in stream.data]

    assert _fingerprints(parallel) == _fingerprints(sequential)
    assert parallel["maps"]["kitchen"]["instances"] == sequential["maps"]["kitchen"]["instances"]
    assert not any(parallel["logs"][e.log_id][s]["cached"] for e in two_logs for s in PER_LOG)
    for name in TABLES:
        a, b = _table(tmp_path / "thread", name), _table(tmp_path / "dask", name)
        assert a.num_rows > 0 and a.num_rows == b.num_rows, name
        assert a.equals(b), name

    counts: dict[str, int] = {}
    for task, _ in ran:
        counts[task] = counts.get(task, 0) + 1
    assert counts == {
        "ingest_task": 2,
        "poses_task": 2,
        "segment_chunk_task": 4,
        "segment_task": 2,
        "map_task": 1,
        "crops_task": 2,
    }
    assert {w for _, w in ran} == workers and len(workers) == 2


def test_infra_configs_name_settings_dask_and_the_nightly_flow_know() -> None:
    infra = Path(__file__).resolve().parents[1] / "infra"
    config = yaml.safe_load((infra / "dask-cluster.yaml").read_text())

    def keys(tree: dict[str, object], prefix: str = "") -> list[str]:
        out: list[str] = []
        for k, v in tree.items():
            out += keys(v, f"{prefix}{k}.") if isinstance(v, dict) else [f"{prefix}{k}"]
        return out

    for key in keys(config):
        dask.config.get(key)  # KeyError for a setting this Dask does not have
    deployments = yaml.safe_load((infra / "prefect.yaml").read_text())["deployments"]
    nightly = next(d for d in deployments if d["name"] == "nightly")["parameters"]
    spec = RunnerSpec.model_validate({**nightly["runner"], "address": "tcp://dask-scheduler:8786"})
    assert spec.kind == "dask" and not spec.cluster_is_local
    assert nightly["segment_chunks"] >= 1
