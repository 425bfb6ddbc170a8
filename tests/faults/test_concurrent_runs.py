"""`bridgenav nightly` on one warehouse: a run SIGKILLed mid-stage leaves it unlocked; of two
runs then started at once the second waits for the first (a --no-wait one refuses, naming the
holder); the warehouse ends as after a single run, no stage computed twice."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
from conftest import require_data
from fault_helpers import (
    duplicate_keys,
    kitchen_logs,
    readers_agree,
    replaced_partitions_with_several_files,
    stray_files,
)

from tasks.warehouse.failpoints import ENV_VAR
from tasks.warehouse.store import read_table

BRIDGENAV = str(Path(sys.executable).with_name("bridgenav"))
TIMEOUT_S = 300


def _env(failpoint: str | None = None) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in (ENV_VAR, "PREFECT_API_URL")}
    return {**env, ENV_VAR: failpoint} if failpoint else env


def _start(args: list[str], out: Path, failpoint: str | None = None) -> subprocess.Popen[bytes]:
    """`bridgenav ARGS` in its own process group (so that what it starts can be ended with it),
    stdout and stderr into ``out``.{stdout,stderr}."""
    return subprocess.Popen(
        [BRIDGENAV, *args], env=_env(failpoint), start_new_session=True,
        stdout=out.with_suffix(".stdout").open("wb"), stderr=out.with_suffix(".stderr").open("wb"),
    )


def _finish(proc: subprocess.Popen[bytes]) -> int:
    code = proc.wait(TIMEOUT_S)
    if code < 0:  # killed: its ephemeral Prefect server (same process group) lives on; end it
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
    return code


def _lock_holder(wh: Path, candidates: set[int], timeout_s: float = 120.0) -> int:
    """The pid the writer lock names, once it names one of ``candidates``."""
    lock, deadline = wh / ".writer.lock", time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        text = lock.read_text().strip() if lock.exists() else ""
        if text.startswith("pid ") and int(text[4:]) in candidates:
            return int(text[4:])
        time.sleep(0.1)
    raise AssertionError(f"no run took the writer lock of {wh} within {timeout_s} s")


def _all_cached(summary: dict[str, Any]) -> bool:
    stages = [s for log in summary["run"]["logs"].values() for s in log.values()]
    return all(s["cached"] for s in [*stages, *summary["run"]["maps"].values()])


@pytest.fixture(scope="module")
def logs_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    src = require_data("sevenscenes-redkitchen")
    return kitchen_logs(tmp_path_factory.mktemp("logs") / "logs", src, 5)


@pytest.fixture(scope="module")
def runs(logs_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """A nightly SIGKILLed inside the map stage, then two nightly runs started at once on the
    same warehouse, and a --no-wait one while they run."""
    base = tmp_path_factory.mktemp("runs")
    wh = base / "wh"
    args = ["--warehouse", str(wh), "nightly", "--logs", str(logs_dir)]
    killed = _finish(_start(args, base / "killed", failpoint="write:instances:temp"))
    stale_lock = (wh / ".writer.lock").read_text().strip()
    a, b = _start(args, base / "a"), _start(args, base / "b")
    procs = {a.pid: ("a", a), b.pid: ("b", b)}
    try:
        holder = _lock_holder(wh, set(procs))
        refused = subprocess.run([BRIDGENAV, "--no-wait", *args], env=_env(), capture_output=True,
                                 text=True, timeout=TIMEOUT_S)
        codes = {name: _finish(p) for name, p in procs.values()}
    finally:
        for _, p in procs.values():
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()
    first = procs[holder][0]
    return {"wh": wh, "base": base, "killed": killed, "stale_lock": stale_lock, "holder": holder,
            "refused": refused, "codes": codes, "first": first,
            "second": "b" if first == "a" else "a"}


@pytest.mark.slow
def test_a_killed_run_leaves_a_stale_name_but_no_lock(runs: dict[str, Any]) -> None:
    assert runs["killed"] == -signal.SIGKILL
    assert runs["stale_lock"].startswith("pid ")
    assert int(runs["stale_lock"][4:]) != runs["holder"]  # the next runs took the lock at once


@pytest.mark.slow
def test_the_second_run_waits_and_a_no_wait_run_refuses_naming_the_holder(
    runs: dict[str, Any],
) -> None:
    base, holder = runs["base"], runs["holder"]
    assert runs["codes"] == {"a": 0, "b": 0}
    assert runs["refused"].returncode == 1
    assert f"is being written by pid {holder}" in runs["refused"].stderr
    told = (base / f"{runs['second']}.stderr").read_text()
    assert f"waiting for pid {holder} to finish writing" in told
    first = json.loads((base / f"{runs['first']}.stdout").read_text())
    second = json.loads((base / f"{runs['second']}.stdout").read_text())
    assert not _all_cached(first)  # it finished what the killed run had left
    assert _all_cached(second)  # it started after the first had written everything


@pytest.mark.slow
def test_the_warehouse_ends_as_after_one_run(runs: dict[str, Any]) -> None:
    wh = runs["wh"]
    assert duplicate_keys(wh) == {}
    assert stray_files(wh) == []
    assert replaced_partitions_with_several_files(wh) == []
    counts = readers_agree(wh)
    assert counts["frames"] == 5 and counts["instances"] > 0 and counts["crops"] > 0
    done = [r["stage"] for r in read_table(wh, "stage_runs").to_pylist() if r["status"] == "done"]
    assert sorted(done) == sorted(set(done))  # no stage computed twice, across all four runs
    assert {"ingest", "poses", "segment", "map", "crops"} <= set(done)
