"""Deployments, log discovery, the writer lock and the retrain-on-new-photos check."""

from __future__ import annotations

import inspect
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
import torch
import yaml
from PIL import Image

from flows.retrain import photos_changed
from tasks.logs.discover import discover_logs
from tasks.photos.folder import photos_table, scan_photo_folder
from tasks.photos.task import merge_photos
from tasks.registry import ModelRecord, register_model
from tasks.warehouse.lock import WarehouseBusy, acquire_writer_lock, writer_lock
from tasks.warehouse.stages import StageKey, StageOutcome, record_stage_run
from tasks.warehouse.store import write_partition

REPO = Path(__file__).resolve().parents[1]


def test_deployments_load_and_match_their_flows() -> None:
    spec = yaml.safe_load((REPO / "infra" / "prefect.yaml").read_text())
    names = {d["name"] for d in spec["deployments"]}
    assert names == {"nightly", "retrain-on-new-photos"}
    from prefect.flows import load_flow_from_entrypoint

    for dep in spec["deployments"]:
        path, _, func = dep["entrypoint"].partition(":")
        flow = load_flow_from_entrypoint(f"{REPO / path}:{func}")
        params = set(inspect.signature(flow.fn).parameters)
        assert set(dep["parameters"]) <= params, dep["name"]
        assert dep["schedules"], dep["name"]


def test_discover_logs_finds_bags_and_frame_folders_only(tmp_path: Path) -> None:
    (tmp_path / "a.bag").write_bytes(b"")
    (tmp_path / "run2").mkdir()
    (tmp_path / "run2" / "metadata.yaml").write_text("rosbag2_bagfile_information: {}\n")
    (tmp_path / "run2" / "run2_0.db3").write_bytes(b"")
    (tmp_path / "scenes").mkdir()
    (tmp_path / "scenes" / "frame-000000.color.jpg").write_bytes(b"")
    (tmp_path / "photos" / "train" / "mug").mkdir(parents=True)
    (tmp_path / "photos" / "train" / "mug" / "0.jpg").write_bytes(b"")
    (tmp_path / "manifest.csv").write_text("path,robot_id,env_id,log_id\na.bag,r7,flat,evening\n")
    found = {e.path.name: (e.robot_id, e.env_id, e.log_id) for e in discover_logs(tmp_path)}
    assert found == {
        "a.bag": ("r7", "flat", "evening"),
        "run2": ("robot0", "home0", "run2"),
        "scenes": ("robot0", "home0", "scenes"),
    }


def test_a_second_writer_waits_or_refuses(tmp_path: Path) -> None:
    code = (
        "import sys, time; from pathlib import Path;"
        "from tasks.warehouse.lock import acquire_writer_lock;"
        f"acquire_writer_lock(Path({str(tmp_path)!r})); print('locked', flush=True);"
        "time.sleep(30)"
    )
    holder = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout is not None and holder.stdout.readline().strip() == "locked"
        with pytest.raises(WarehouseBusy, match="being written by pid"):
            acquire_writer_lock(tmp_path, wait=False)
        with pytest.raises(WarehouseBusy):
            acquire_writer_lock(tmp_path, wait=True, poll_s=0.1, timeout_s=0.5)
    finally:
        holder.kill()
        holder.wait()
    acquire_writer_lock(tmp_path, wait=False)  # free again once the holder is gone


def test_a_busy_lock_never_names_an_exited_process(tmp_path: Path) -> None:
    """Between taking the lock and writing its name, a new holder leaves the old name (a killed
    run's) in the file: the waiter must not report that dead process as the writer."""
    import fcntl

    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    lock = tmp_path / ".writer.lock"
    lock.write_text(f"pid {dead.pid}")
    with lock.open("a+") as holder:  # holds the lock without having written its name yet
        fcntl.flock(holder.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        with pytest.raises(WarehouseBusy) as busy:
            acquire_writer_lock(tmp_path, wait=False)
    assert f"pid {dead.pid}" not in str(busy.value)
    assert "being written by another process" in str(busy.value)


def test_a_busy_lock_names_a_holder_that_writes_its_name_late(tmp_path: Path) -> None:
    """A new holder empties the lock file, then writes its name: a waiter reading the file in
    between must wait for the name rather than report an anonymous writer."""
    import fcntl
    import os
    import threading
    import time

    lock = tmp_path / ".writer.lock"
    with lock.open("a+") as holder:  # holds the lock, its file still empty
        fcntl.flock(holder.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)

        def write_name() -> None:
            time.sleep(0.08)
            holder.write(f"pid {os.getpid()}")
            holder.flush()

        late = threading.Thread(target=write_name)
        late.start()
        with pytest.raises(WarehouseBusy) as busy:
            acquire_writer_lock(tmp_path, wait=False)
        late.join()
    assert f"being written by pid {os.getpid()}" in str(busy.value)


def test_a_served_flow_holds_the_lock_for_its_run_only(tmp_path: Path) -> None:
    probe = (
        "import sys; from pathlib import Path;"
        "from tasks.warehouse.lock import WarehouseBusy, acquire_writer_lock\n"
        f"try: acquire_writer_lock(Path({str(tmp_path)!r}), wait=False)\n"
        "except WarehouseBusy: sys.exit(3)"
    )

    def other_writer() -> int:
        return subprocess.run([sys.executable, "-c", probe], cwd=REPO).returncode

    with writer_lock(tmp_path):
        assert other_writer() == 3
        with writer_lock(tmp_path):  # nested (a flow inside a CLI command): still held after
            pass
        assert other_writer() == 3
    assert other_writer() == 0


def _photo(path: Path, colour: tuple[int, int, int]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(np.full((40, 60, 3), colour, np.uint8)).save(path)


def test_retrain_check_fires_when_a_photo_is_added_and_stays_quiet_otherwise(
    tmp_path: Path,
) -> None:
    wh, env, version = tmp_path / "wh", "home", "map-1"
    folder = tmp_path / "photos"
    _photo(folder / "train" / "mug" / "a.png", (200, 10, 10))
    _photo(folder / "query" / "mug" / "q.png", (190, 20, 10))
    merge_photos(wh, env, photos_table(scan_photo_folder(folder), env, "", 1).table)
    links = pa.table(
        {
            "robot_id": pa.nulls(1, pa.string()),
            "env_id": [env],
            "object_name": ["mug"],
            "map_version": [version],
            "instance_id": pa.array([3], pa.int32()),
            "link_source": ["manual"],
            "confidence": [1.0],
            "fingerprint": ["l"],
        }
    )
    write_partition(wh, "photo_links", links, "l")
    record_stage_run(
        wh,
        StageKey(env),
        StageOutcome("map", "m", False),
        {"deblur": "none"},
        {},
        None,
        0,
        partition={"env_id": env, "map_version": version},
    )
    assert photos_changed(wh, env)  # no model yet

    from tasks.datasets import linked_photos_fingerprint

    register_model(
        wh,
        ModelRecord(
            env_id=env,
            model_version="crossia-1",
            method="crossia",
            shots=1,
            backbone="x",
            hyperparams={},
            seed=0,
            curve=[],
            wall_s=0.0,
            input_fingerprints={
                "photos": linked_photos_fingerprint(wh, env, version),
                "map_version": version,
            },
        ),
        {"w": torch.zeros(1)},
    )
    assert not photos_changed(wh, env)

    _photo(folder / "train" / "mug" / "b.png", (10, 200, 10))
    merge_photos(wh, env, photos_table(scan_photo_folder(folder), env, "", 2).table)
    assert photos_changed(wh, env)
