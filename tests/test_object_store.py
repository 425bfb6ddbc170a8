"""A warehouse at an object-store URL: fsspec's memory:// in-process, and a local S3 API (moto)."""

from __future__ import annotations

import json
import logging
import os
import uuid
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import fsspec
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import torch
from conftest import require_data
from PIL import Image
from typer.testing import CliRunner

from flows.cli import app
from flows.ingest import ingest_flow
from tasks.locate.calibration import calibration_path, load_calibration
from tasks.logs.fixtures import sevenscenes_to_log
from tasks.logs.manifest import LogEntry
from tasks.registry import ModelRecord, find_model, load_weights, register_model
from tasks.warehouse.catalog import catalog_path, connect, refresh_catalog
from tasks.warehouse.location import (
    RemoteWarehouse,
    WarehouseRoot,
    default_state_dir,
    file_exists,
    open_warehouse,
    read_bytes,
    warehouse_file,
    write_bytes_atomic,
)
from tasks.warehouse.status import stage_status
from tasks.warehouse.store import (
    partition_fingerprint,
    read_partition,
    read_table,
    write_partition,
)

N_FRAMES = 12
KEY = {"env_id": "home", "log_id": "a"}
runner = CliRunner()


def _poses(log_id: str, n: int, x: float = 0.0) -> pa.Table:
    zeros = [0.0] * n
    return pa.table(
        {
            "robot_id": ["r1"] * n,
            "env_id": ["home"] * n,
            "log_id": [log_id] * n,
            "frame_idx": list(range(n)),
            "stamp_ns": [i * 1_000_000 for i in range(n)],
            "x": [x] * n,
            "y": zeros,
            "z": zeros,
            "qx": zeros,
            "qy": zeros,
            "qz": zeros,
            "qw": [1.0] * n,
            "source": ["tf"] * n,
            "fingerprint": ["fp"] * n,
        }
    )


def _remote(url: str, state: Path | None) -> RemoteWarehouse:
    root = open_warehouse(url, state)
    assert isinstance(root, RemoteWarehouse)
    return root


def _names(root: RemoteWarehouse, *parts: str) -> list[str]:
    return sorted(p.rsplit("/", 1)[-1] for p in root.fs.ls(root.path(*parts), detail=False))


@pytest.fixture
def mem(tmp_path: Path) -> Iterator[RemoteWarehouse]:
    root = _remote(f"memory://wh-{uuid.uuid4().hex}", tmp_path / "state")
    yield root
    if root.fs.exists(root.root):
        root.fs.rm(root.root, recursive=True)


@pytest.fixture(scope="module")
def small_log(tmp_path_factory: pytest.TempPathFactory) -> LogEntry:
    src = require_data("sevenscenes-redkitchen")
    out = tmp_path_factory.mktemp("log") / "kitchen.bag"
    sevenscenes_to_log(src, out, "ros1", with_tf=True, n_frames=N_FRAMES, compressed=True)
    return LogEntry(out, "robot1", "kitchen", "kitchen")


def test_a_url_is_remote_with_local_state_and_a_path_stays_a_path(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.delenv("BRIDGENAV_STATE", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    assert open_warehouse(tmp_path / "wh") == tmp_path / "wh"
    assert open_warehouse(f"file://{tmp_path}/wh") == tmp_path / "wh"
    default = _remote("s3://bucket/prefix/", None)
    assert default.url == "s3://bucket/prefix" and default.root == "bucket/prefix"
    assert default.local == default_state_dir("s3://bucket/prefix")
    assert default.local.parent == tmp_path / "cache" / "bridgenav"
    assert _remote("s3://other/prefix", None).local != default.local
    monkeypatch.setenv("BRIDGENAV_STATE", str(tmp_path / "st"))
    assert _remote("memory://x", None).local == tmp_path / "st"
    assert _remote("memory://x", tmp_path / "given").local == tmp_path / "given"
    monkeypatch.setenv("BRIDGENAV_WAREHOUSE", "memory://from-env")
    assert str(open_warehouse()) == "memory://from-env"


def test_write_replace_and_read_back_through_fsspec(mem: RemoteWarehouse) -> None:
    first = write_partition(mem, "poses", _poses("a", 3), "f" * 64)
    write_partition(mem, "poses", _poses("a", 5, x=1.0), "e" * 64)
    write_partition(mem, "poses", _poses("b", 2), "d" * 64)
    assert first == "memory://" + mem.path(
        "tables", "poses", "env_id=home", "log_id=a", "part-ffffffffffffffff.parquet"
    )
    assert _names(mem, "tables", "poses", "env_id=home", "log_id=a") == [
        "part-eeeeeeeeeeeeeeee.parquet"
    ]
    back = read_partition(mem, "poses", KEY)
    assert back.num_rows == 5 and back.column("x").to_pylist() == [1.0] * 5
    assert partition_fingerprint(mem, "poses", KEY) == "e" * 64
    assert partition_fingerprint(mem, "poses", {"env_id": "home", "log_id": "c"}) is None
    assert read_partition(mem, "poses", {"env_id": "home", "log_id": "c"}).num_rows == 0
    whole = read_table(mem, "poses", filters=[("log_id", "=", "b")], columns=["x"])
    assert whole.num_rows == 2 and whole.column_names == ["x"]
    assert read_table(mem, "crops").num_rows == 0
    path = mem.path("tables", "poses", "env_id=home", "log_id=a", "part-eeeeeeeeeeeeeeee.parquet")
    with mem.fs.open(path, "rb") as fh:
        assert pq.read_schema(fh).metadata[b"bridgenav.fingerprint"] == b"e" * 64
    # Appends (replace=False) add files beside the old ones.
    write_partition(mem, "poses", _poses("b", 1), "c" * 64, replace=False)
    assert read_partition(mem, "poses", {"env_id": "home", "log_id": "b"}).num_rows == 3


def test_a_replacement_is_in_place_before_the_old_file_goes(
    mem: RemoteWarehouse, monkeypatch: pytest.MonkeyPatch
) -> None:
    write_partition(mem, "poses", _poses("a", 3), "a" * 64)
    fs = mem.fs

    def boom(*args: object, **kwargs: object) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(fs, "pipe_file", boom)
    with pytest.raises(KeyboardInterrupt):
        write_partition(mem, "poses", _poses("a", 9), "b" * 64)
    assert read_partition(mem, "poses", KEY).num_rows == 3  # a failed PUT changes nothing
    monkeypatch.undo()
    monkeypatch.setattr(fs, "rm_file", boom)
    with pytest.raises(KeyboardInterrupt):
        write_partition(mem, "poses", _poses("a", 9), "b" * 64)
    # Killed while removing the old file: the new one is already complete at its final key.
    assert _names(mem, "tables", "poses", "env_id=home", "log_id=a") == [
        "part-aaaaaaaaaaaaaaaa.parquet",
        "part-bbbbbbbbbbbbbbbb.parquet",
    ]
    monkeypatch.undo()
    write_partition(mem, "poses", _poses("a", 9), "b" * 64)
    assert read_partition(mem, "poses", KEY).num_rows == 9


def test_a_store_without_atomic_put_writes_a_temporary_then_renames(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # A RemoteWarehouse made directly (open_warehouse turns file:// into a Path) drives the
    # fsspec code path on the local disk, whose filesystem renames instead of PUTting.
    wh = RemoteWarehouse(f"file://{tmp_path}/wh", tmp_path / "state")
    assert not wh.atomic_put
    write_partition(wh, "poses", _poses("a", 3), "a" * 64)
    directory = tmp_path / "wh" / "tables" / "poses" / "env_id=home" / "log_id=a"

    def boom(*args: object, **kwargs: object) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(wh.fs, "mv", boom)
    with pytest.raises(KeyboardInterrupt):
        write_partition(wh, "poses", _poses("a", 9), "b" * 64)
    assert sorted(p.name for p in directory.iterdir()) == ["part-aaaaaaaaaaaaaaaa.parquet"]
    monkeypatch.undo()
    write_partition(wh, "poses", _poses("a", 9), "b" * 64)
    assert sorted(p.name for p in directory.iterdir()) == ["part-bbbbbbbbbbbbbbbb.parquet"]
    assert read_partition(wh, "poses", KEY).num_rows == 9


def test_duckdb_views_read_the_remote_files_and_the_catalog_is_local(
    mem: RemoteWarehouse, monkeypatch: pytest.MonkeyPatch
) -> None:
    write_partition(mem, "poses", _poses("a", 3), "a" * 64)
    write_partition(mem, "poses", _poses("b", 4), "b" * 64)
    path = refresh_catalog(mem)
    assert path == mem.local / "bridgenav.duckdb" == catalog_path(mem) and path.is_file()
    assert not mem.fs.exists(mem.path("bridgenav.duckdb"))
    con = connect(mem)
    try:
        assert con.execute("SELECT count(*) FROM poses").fetchone() == (7,)
        assert con.execute("SELECT count(*) FROM crops").fetchone() == (0,)
        assert con.execute("SELECT typeof(stamp_ns) FROM poses LIMIT 1").fetchone() == ("BIGINT",)
    finally:
        con.close()
    # New files show up without a refresh: the views are globs, resolved at query time.
    write_partition(mem, "poses", _poses("c", 2), "c" * 64)
    monkeypatch.setenv("BRIDGENAV_STATE", str(mem.local))
    con = connect(mem.url)  # what an analyst types
    try:
        rows = con.execute("SELECT log_id, count(*) FROM poses GROUP BY 1 ORDER BY 1").fetchall()
    finally:
        con.close()
    assert rows == [("a", 3), ("b", 4), ("c", 2)]

    result = runner.invoke(
        app,
        ["--warehouse", mem.url, "--state-dir", str(mem.local), "sql",
         "SELECT count(*) AS n_poses FROM poses"],
    )
    assert result.exit_code == 0, result.output
    assert "n_poses" in result.output and "9" in result.output


def test_the_registry_keeps_weights_in_the_object_store(mem: RemoteWarehouse) -> None:
    torch.manual_seed(0)
    state = {"w": torch.randn(3, 4), "b": torch.zeros(4)}
    record = ModelRecord("home", "deblur-x", "deblur_net", None, "DeblurNet", {"lr": 0.1}, 0,
                         {"frames": "fp"}, [1.0, 0.5], 1.0)
    saved = register_model(mem, record, state)
    assert saved == mem.uri("models", "home", "deblur-x.pt")
    row = find_model(mem, "home", "deblur-x")
    assert row is not None and row["weights_path"] == "models/home/deblur-x.pt"
    back = load_weights(mem, "home", "deblur-x")
    assert back.keys() == state.keys() and all(torch.equal(back[k], state[k]) for k in state)


def test_single_files_go_whole_to_the_store_or_the_disk(
    mem: RemoteWarehouse, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    url = warehouse_file(mem, "reports/home/r.html")
    assert url == "memory://" + mem.path("reports", "home", "r.html")
    assert not file_exists(url)
    with pytest.raises(FileNotFoundError):
        read_bytes(url)
    write_bytes_atomic(url, b"<html>1</html>")
    write_bytes_atomic(url, b"<html>2</html>")
    assert file_exists(url) and read_bytes(url) == b"<html>2</html>"
    assert _names(mem, "reports", "home") == ["r.html"]

    local = warehouse_file(tmp_path / "wh", "runs/s.json")
    assert local == tmp_path / "wh" / "runs" / "s.json"
    write_bytes_atomic(local, b"{}")
    assert read_bytes(local) == b"{}" and file_exists(local)
    assert [p.name for p in local.parent.iterdir()] == ["s.json"]  # no temporary left

    # A store without atomic PUT: a failed rename leaves the old object whole.
    plain = RemoteWarehouse(f"file://{tmp_path}/plain", tmp_path / "state")
    target = warehouse_file(plain, "models/home/locate-x.json")
    write_bytes_atomic(target, b"old")

    def boom(*args: object, **kwargs: object) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(plain.fs, "mv", boom)
    with pytest.raises(KeyboardInterrupt):
        write_bytes_atomic(target, b"new")
    monkeypatch.undo()
    assert read_bytes(target) == b"old"
    assert sorted(p.name for p in (tmp_path / "plain" / "models" / "home").iterdir()) == [
        "locate-x.json"
    ]


def _frames_and_poses(root: WarehouseRoot) -> tuple[pa.Table, pa.Table]:
    frames = read_table(root, "frames").sort_by("frame_idx")
    poses = read_table(root, "poses").sort_by("frame_idx")
    return frames, poses


def test_ingest_flow_on_a_memory_url_gives_the_rows_of_a_local_root(
    small_log: LogEntry, mem: RemoteWarehouse, tmp_path: Path
) -> None:
    local = tmp_path / "local"
    on_disk = ingest_flow(warehouse=local, logs=[small_log], progress=False)
    remote = ingest_flow(warehouse=mem, logs=[small_log], progress=False)
    for a, b in zip(on_disk, remote, strict=True):
        assert a["ingest"]["fingerprint"] == b["ingest"]["fingerprint"]
        assert a["poses"]["fingerprint"] == b["poses"]["fingerprint"]
    frames, poses = _frames_and_poses(mem)
    assert frames.num_rows == N_FRAMES and poses.num_rows == N_FRAMES
    local_frames, local_poses = _frames_and_poses(local)
    assert frames.equals(local_frames) and poses.equals(local_poses)
    assert not (mem.local / "tables").exists()  # data went to the store, not the state dir

    again = ingest_flow(warehouse=mem, logs=[small_log], progress=False)
    assert again[0]["ingest"]["cached"] and again[0]["poses"]["cached"]
    status = {(r["stage"], r["cache"]) for r in stage_status(mem)}
    assert status == {("ingest", "current"), ("poses", "current")}
    con = connect(mem)
    try:
        runs = con.execute("SELECT stage, status FROM stage_runs ORDER BY started_ns").fetchall()
    finally:
        con.close()
    assert runs == [("ingest", "done"), ("poses", "done"), ("ingest", "cached"),
                    ("poses", "cached")]


@pytest.fixture(scope="module")
def s3_endpoint() -> Iterator[str]:
    """A local S3 API (moto) with one bucket; the endpoint is set in fsspec's config."""
    server_mod = pytest.importorskip("moto.server")
    pytest.importorskip("s3fs")
    logging.getLogger("werkzeug").setLevel(logging.ERROR)
    server = server_mod.ThreadedMotoServer(ip_address="127.0.0.1", port=0, verbose=False)
    server.start()
    host, port = server.get_host_and_port()
    endpoint = f"http://{host}:{port}"
    saved_env = {k: os.environ.get(k) for k in _S3_ENV}
    saved_conf = fsspec.config.conf.get("s3")
    os.environ.update(_S3_ENV)
    fsspec.config.conf["s3"] = {"endpoint_url": endpoint}
    try:
        fsspec.filesystem("s3").mkdir("bucket")
        yield endpoint
    finally:
        server.stop()
        for k, v in saved_env.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
        if saved_conf is None:
            fsspec.config.conf.pop("s3", None)
        else:
            fsspec.config.conf["s3"] = saved_conf


_S3_ENV = {
    "AWS_ACCESS_KEY_ID": "testing",
    "AWS_SECRET_ACCESS_KEY": "testing",
    "AWS_DEFAULT_REGION": "us-east-1",
}


def test_partitions_views_and_files_on_a_real_s3_api(s3_endpoint: str, tmp_path: Path) -> None:
    wh = _remote(f"s3://bucket/{uuid.uuid4().hex}", tmp_path / "state")
    summary = warehouse_file(wh, "runs/nightly-1.json")
    assert isinstance(summary, str) and summary.startswith("s3://bucket/")
    write_bytes_atomic(summary, b'{"ok": true}')
    assert file_exists(summary) and read_bytes(summary) == b'{"ok": true}'
    write_partition(wh, "poses", _poses("a", 3), "a" * 64)
    write_partition(wh, "poses", _poses("a", 5, x=2.0), "b" * 64)
    assert _names(wh, "tables", "poses", "env_id=home", "log_id=a") == [
        "part-bbbbbbbbbbbbbbbb.parquet"
    ]
    assert read_partition(wh, "poses", KEY).column("x").to_pylist() == [2.0] * 5
    refresh_catalog(wh)
    con = connect(wh)
    try:
        assert con.execute("SELECT count(*), max(x) FROM poses").fetchone() == (5, 2.0)
    finally:
        con.close()


def test_the_cli_ingests_into_s3(
    s3_endpoint: str, small_log: LogEntry, monkeypatch: pytest.MonkeyPatch
) -> None:
    # In-process, with this session's Prefect home as the state dir, so that configuring
    # Prefect for the command changes nothing for the tests that follow.
    for key, value in os.environ.items():
        if key.startswith("PREFECT_"):
            monkeypatch.setenv(key, value)
    state = Path(os.environ["PREFECT_HOME"]).parent
    url = f"s3://bucket/{uuid.uuid4().hex}"
    result = runner.invoke(
        app,
        ["--warehouse", url, "--state-dir", str(state), "ingest", str(small_log.path),
         "--robot-id", "robot1", "--env-id", "kitchen"],
    )
    assert result.exit_code == 0, (result.output, result.exception)
    assert (state / ".writer.lock").is_file() and (state / "bridgenav.duckdb").is_file()
    wh = _remote(url, state)
    frames, poses = _frames_and_poses(wh)
    assert frames.num_rows == N_FRAMES and poses.num_rows == N_FRAMES
    con = connect(wh)
    try:
        assert con.execute("SELECT count(*) FROM frames").fetchone() == (N_FRAMES,)
    finally:
        con.close()


def _colour_crops(root: Path) -> None:
    """An import-crops folder: three colours, three robot crops and three query photos each."""
    colours = {"red": (200, 30, 30), "green": (30, 200, 30), "blue": (30, 30, 200)}
    for k, (name, rgb) in enumerate(colours.items()):
        for i in range(3):
            for kind, seed in (("robot", 10 * k + i), ("photos/query", 100 + 10 * k + i)):
                noise = np.random.default_rng(seed).integers(0, 40, (48, 48, 3))
                path = root / kind / name / f"{i}.png"
                path.parent.mkdir(parents=True, exist_ok=True)
                Image.fromarray(np.clip(np.array(rgb) + noise, 0, 255).astype(np.uint8)).save(path)


@pytest.mark.parametrize("store", ["memory", "s3"])
def test_import_crops_embed_evaluate_and_locate_through_the_cli(
    store: str, tmp_path: Path, request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch
) -> None:
    if store == "s3":
        request.getfixturevalue("s3_endpoint")
    url = f"{store}://{'bucket/' if store == 's3' else ''}imp-{uuid.uuid4().hex}"
    for key, value in os.environ.items():  # as in test_the_cli_ingests_into_s3
        if key.startswith("PREFECT_"):
            monkeypatch.setenv(key, value)
    state = Path(os.environ["PREFECT_HOME"]).parent
    _colour_crops(tmp_path / "dataset")

    def cli(*args: str) -> Any:
        result = runner.invoke(app, ["--warehouse", url, "--state-dir", str(state), *args])
        assert result.exit_code == 0, (result.output, result.exception)
        return json.loads(result.stdout)  # progress bars go to stderr

    wh = _remote(url, state)
    try:
        imported = cli("import-crops", str(tmp_path / "dataset"), "--env-id", "imp")
        assert imported["rows"] == 9 + 3 and not imported["cached"]  # crops + links
        assert not cli("embed", "--model", "pretrained", "--env-id", "imp")["cached"]
        done = {e["method"]: e for e in cli("evaluate", "--env-id", "imp") if "skipped" not in e}
        assert set(done) == {"sift", "pretrained"}
        assert done["pretrained"]["sr"] == 1.0  # each colour's photos find its own crops
        assert read_table(wh, "crops").num_rows == 9
        assert read_table(wh, "eval_results").num_rows == 2
        located = cli("locate", str(tmp_path / "dataset/photos/query/red/0.png"), "--env-id", "imp")
        assert located["top"][0]["object_name"] == "red"
        calibration = load_calibration(calibration_path(wh, "imp", "pretrained"))
        assert calibration is not None and located["threshold"] == calibration.threshold
        assert wh.fs.isfile(wh.path("models", "imp", "locate-pretrained.json"))
    finally:
        if wh.fs.exists(wh.root):
            wh.fs.rm(wh.root, recursive=True)
