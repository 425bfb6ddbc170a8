"""The learning path on an object-store warehouse (fsspec's memory://, in-process): nightly on a
real log with user photos and manual links gives the models, evaluations and calibration of a
local warehouse; reports, run summaries and weights are objects of the store; the learning
commands take the URL."""

from __future__ import annotations

import json
import os
import uuid
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
from conftest import require_data
from test_nightly_flow import TINY_TRAINING, _photographed_objects
from typer.testing import CliRunner

from flows.cli import app
from flows.nightly import nightly_flow
from flows.run import run_flow
from tasks.locate.calibration import calibration_path, load_calibration
from tasks.logs.discover import discover_logs
from tasks.logs.fixtures import sevenscenes_to_log
from tasks.report.render import Report
from tasks.report.task import report_markdown
from tasks.warehouse.location import (
    RemoteWarehouse,
    WarehouseRoot,
    file_exists,
    open_warehouse,
    read_bytes,
)
from tasks.warehouse.store import read_table

ENV = "home"
N_FRAMES = 12  # the instances photographed have a crop in every frame: 6 photos each
runner = CliRunner()


@dataclass(frozen=True)
class Runs:
    local: Path
    remote: RemoteWarehouse
    photos: Path
    local_summary: dict[str, Any]
    remote_summary: dict[str, Any]


def _nightly(warehouse: WarehouseRoot, logs: Path, photos: Path, links: Path) -> dict[str, Any]:
    return nightly_flow(
        warehouse=warehouse, logs_dir=logs, photos_dir=photos, links_csv=links, robot_id="robot",
        env_id=ENV, train_overrides=TINY_TRAINING, sift_keypoints=100, progress=False,
    )


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Runs]:
    """The same nightly on a local folder and on memory://.  The perception tables are computed
    once, locally, and copied to the store as plain files (so the remote nightly finds its raw
    to crops stages cached); everything from the photos on runs on each root."""
    logs = tmp_path_factory.mktemp("logs")
    sevenscenes_to_log(require_data("sevenscenes-redkitchen"), logs / "kitchen.bag", "ros1",
                       with_tf=True, n_frames=N_FRAMES, compressed=True)
    local = tmp_path_factory.mktemp("wh")
    run_flow(warehouse=local, logs=discover_logs(logs, "robot", ENV), progress=False)
    remote = open_warehouse(f"memory://wh-{uuid.uuid4().hex}", tmp_path_factory.mktemp("state"))
    assert isinstance(remote, RemoteWarehouse)
    remote.fs.put(str(local / "tables"), remote.path("tables"), recursive=True)
    photos = tmp_path_factory.mktemp("user") / "photos"
    links = _photographed_objects(local, photos)
    try:
        local_summary = _nightly(local, logs, photos, links)
        yield Runs(local, remote, photos, local_summary, _nightly(remote, logs, photos, links))
    finally:
        remote.fs.rm(remote.root, recursive=True)


def _results(root: WarehouseRoot) -> list[tuple[Any, ...]]:
    rows = read_table(root, "eval_results").sort_by("run_id").to_pylist()
    return [(r["run_id"], r["method"], r["sr"], r["mrr"], r["n_queries"]) for r in rows]


def test_remote_nightly_evaluates_like_a_local_one(runs: Runs) -> None:
    remote, local = runs.remote_summary["envs"][ENV], runs.local_summary["envs"][ENV]
    assert remote["links"]["linked"] == 3 and remote["links"]["link_source"] == ["manual"]
    assert [e["method"] for e in remote["evaluations"]] == ["sift", "pretrained", "crossia"]
    perception = runs.remote_summary["run"]
    assert all(s["cached"] for log in perception["logs"].values() for s in log.values())
    assert all(m["cached"] for m in perception["maps"].values())
    results = _results(runs.remote)
    assert len(results) == 3 and results == _results(runs.local)
    version = remote["models"]["crossia"]["model_version"]
    assert version == local["models"]["crossia"]["model_version"]
    assert not remote["models"]["crossia"]["cached"]  # trained on the remote data, not reused
    assert runs.remote.fs.isfile(runs.remote.path("models", ENV, f"{version}.pt"))

    cal = load_calibration(calibration_path(runs.remote, ENV, version))
    local_cal = load_calibration(calibration_path(runs.local, ENV, version))
    assert cal is not None and local_cal is not None
    assert cal.fingerprint == local_cal.fingerprint and cal.threshold == local_cal.threshold
    assert remote["locate_calibration"][0]["threshold"] == cal.threshold


def test_report_and_run_summary_are_objects_of_the_store(runs: Runs) -> None:
    wh = runs.remote
    report = runs.remote_summary["envs"][ENV]["report"]
    prefix = wh.uri("reports", ENV) + "/"
    assert report["path"].startswith(prefix) and not report["cached"]
    html = read_bytes(report["path"]).decode()
    assert read_bytes(prefix + "report-latest.html").decode() == html
    assert '<section id="locate">' in html and f"warehouse: {wh.url}" in html
    for *_, sr, mrr, _n in _results(wh):
        assert f">{sr:.3f}<" in html and f">{mrr:.3f}<" in html
    summary_file = runs.remote_summary["summary_file"]
    assert summary_file.startswith(wh.uri("runs", "nightly-"))
    assert json.loads(read_bytes(summary_file))["logs"] == runs.remote_summary["logs"]
    # Only machine state stays on the machine (the catalog), no data.
    assert (wh.local / "bridgenav.duckdb").is_file()
    assert not [p.name for p in wh.local.iterdir()
                if p.name in ("tables", "models", "reports", "runs")]
    assert file_exists(report["path"]) and not file_exists(prefix + "missing.html")
    markdown = report_markdown(ENV, Report(report["path"], [], None, 0.0))
    assert f"[HTML report]({report['path']})" in markdown  # the Prefect artifact links the URL


def test_a_second_remote_nightly_is_all_cached(runs: Runs) -> None:
    logs = Path(runs.remote_summary["logs"][0]).parent
    again = _nightly(runs.remote, logs, runs.photos, runs.photos.parent / "links.csv")
    env = again["envs"][ENV]
    assert env["report"]["cached"]
    assert env["report"]["path"] == runs.remote.uri("reports", ENV, "report-latest.html")
    assert env["models"]["crossia"]["cached"]
    assert all(e["cached"] for e in env["evaluations"])
    assert len(_results(runs.remote)) == 3


@pytest.fixture
def same_prefect(monkeypatch: pytest.MonkeyPatch) -> Path:
    """A state dir whose Prefect settings are this session's, so that an in-process command
    configuring Prefect for it changes nothing for the tests that follow."""
    for key, value in os.environ.items():
        if key.startswith("PREFECT_"):
            monkeypatch.setenv(key, value)
    return Path(os.environ["PREFECT_HOME"]).parent


def _cli(url: str, state: Path, *args: str) -> Any:
    result = runner.invoke(app, ["--warehouse", url, "--state-dir", str(state), *args])
    assert result.exit_code == 0, (result.output, result.exception)
    return json.loads(result.stdout)  # progress bars go to stderr


def test_learning_commands_take_the_url(runs: Runs, same_prefect: Path) -> None:
    url = runs.remote.url
    added = _cli(url, same_prefect, "photos", "add", str(runs.photos), "--env-id", ENV)
    assert added["cached"] and added["added"] == 0
    embedded = _cli(url, same_prefect, "embed", "--model", "pretrained", "--env-id", ENV)
    assert embedded["cached"]
    evaluated = _cli(url, same_prefect, "evaluate", "--env-id", ENV, "--sift-keypoints", "100")
    done = {e["method"]: e for e in evaluated if "skipped" not in e}
    version = runs.remote_summary["envs"][ENV]["models"]["crossia"]["model_version"]
    assert set(done) == {"sift", "pretrained", "crossia"}
    assert done["sift"]["cached"] and done["pretrained"]["cached"]
    assert done["crossia"]["model_version"] == version
    query = sorted((runs.photos / "query").rglob("*.jpg"))[0]
    located = _cli(url, same_prefect, "locate", str(query), "--env-id", ENV)
    assert located["model_version"] == version and located["embeddings"] == "stored"
    cal = load_calibration(calibration_path(runs.remote, ENV, version))
    assert cal is not None and located["threshold"] == cal.threshold
