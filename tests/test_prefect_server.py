"""The early Prefect server: started before the imports, used by the flows, stopped at exit."""

from __future__ import annotations

import json
import os
import sqlite3
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from conftest import require_data

from flows.prefect_server import start_early
from tasks.logs.fixtures import sevenscenes_to_log

REPO = Path(__file__).resolve().parents[1]

PROBE = textwrap.dedent(
    """
    import json, os, sys
    from pathlib import Path
    from flows.prefect_env import configure_prefect
    from flows.prefect_server import start_early, wait_ready

    configure_prefect(Path(sys.argv[1]))
    server = start_early()
    assert server is not None
    from prefect import flow  # imported while the server boots

    @flow(name="early-server-probe")
    def probe() -> int:
        return 7

    wait_ready()
    print(json.dumps({"result": probe(), "api": os.environ["PREFECT_API_URL"],
                      "pid": server.process.pid}))
    """
)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def test_a_command_flow_runs_on_the_early_server_and_the_server_stops(tmp_path: Path) -> None:
    env = {k: v for k, v in os.environ.items() if not k.startswith("PREFECT_")}
    env.pop("BRIDGENAV_OWN_PREFECT_API", None)
    out = subprocess.run(
        [sys.executable, "-c", PROBE, str(tmp_path)],
        cwd=REPO, env=env, capture_output=True, text=True, timeout=180, check=False,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    info = json.loads(out.stdout.strip().splitlines()[-1])
    assert info["result"] == 7 and info["api"].startswith("http://127.0.0.1:")
    deadline = time.monotonic() + 10
    while _alive(info["pid"]) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not _alive(info["pid"]), "the server outlived its command"
    with sqlite3.connect(tmp_path / ".prefect" / "prefect.db") as db:
        runs = db.execute(
            "SELECT flow_run.state_type FROM flow_run JOIN flow ON flow.id = flow_run.flow_id "
            "WHERE flow.name = 'early-server-probe'"
        ).fetchall()
    assert runs == [("COMPLETED",)]  # recorded in the warehouse's own Prefect database


def test_nothing_is_started_once_prefect_is_imported() -> None:
    import prefect  # noqa: F401  (this test session's settings are fixed)

    assert start_early() is None


def test_a_dask_run_records_every_task_in_the_warehouse_prefect_database(tmp_path: Path) -> None:
    """`bridgenav run --runner dask`: the local cluster's workers inherit the command's
    PREFECT_API_URL (its early server), and each task they ran is recorded, completed."""
    src = require_data("sevenscenes-redkitchen")
    bag = sevenscenes_to_log(src, tmp_path / "kitchen.bag", "ros1", with_tf=True, n_frames=6,
                             compressed=True)
    env = {k: v for k, v in os.environ.items() if not k.startswith("PREFECT_")}
    env.pop("BRIDGENAV_OWN_PREFECT_API", None)
    wh = tmp_path / "wh"
    out = subprocess.run(
        [str(Path(sys.executable).with_name("bridgenav")), "--warehouse", str(wh), "run",
         str(bag), "--robot-id", "r1", "--env-id", "kitchen", "--runner", "dask",
         "--dask-workers", "2"],
        env=env, capture_output=True, text=True, timeout=300, check=False,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    with sqlite3.connect(wh / ".prefect" / "prefect.db") as db:
        tasks = db.execute("SELECT name, state_type FROM task_run").fetchall()
    stages = sorted(name.rsplit("-", 1)[0] for name, _ in tasks)
    assert stages == ["build-map", "cut-crops", "estimate-poses", "ingest-log", "segment-log"]
    assert {state for _, state in tasks} == {"COMPLETED"}


KILLED = textwrap.dedent(
    """
    import os, signal, sys
    from pathlib import Path
    from flows.prefect_env import configure_prefect
    from flows.prefect_server import start_early, wait_ready

    configure_prefect(Path(sys.argv[1]))
    server = start_early()
    wait_ready()
    print(server.process.pid, flush=True)
    os.kill(os.getpid(), signal.SIGKILL)  # no atexit handler runs
    """
)


@pytest.mark.skipif(sys.platform != "linux", reason="parent-death signal is Linux's")
def test_the_server_of_a_killed_command_does_not_outlive_it(tmp_path: Path) -> None:
    env = {k: v for k, v in os.environ.items() if not k.startswith("PREFECT_")}
    env.pop("BRIDGENAV_OWN_PREFECT_API", None)
    out = subprocess.run([sys.executable, "-c", KILLED, str(tmp_path)], cwd=REPO, env=env,
                         capture_output=True, text=True, timeout=180, check=False)
    assert out.returncode == -9, out.stderr[-3000:]
    pid = int(out.stdout.strip().splitlines()[-1])
    deadline = time.monotonic() + 15
    while _alive(pid) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not _alive(pid)
