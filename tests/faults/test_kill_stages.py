"""A run SIGKILLed inside any stage, then re-run, ends exactly as an uninterrupted run.

Every stage of `run` and the train / framing / embed / evaluate stages of `nightly` are killed
at two failpoints each: once its tables are computed but none is written, and once a partition file
is complete under its temporary name (for stages writing several tables, after the first is in
place).  Each killed run starts from what the kills before it left, as a crashed nightly job
would be restarted.  After every kill the readers (DuckDB views, read_table) see only finished
files and no duplicate keys, and every partition present is the uninterrupted run's; the final
re-run makes the whole warehouse equal to it (fingerprints, row counts, row contents).
"""

from __future__ import annotations

import signal
from pathlib import Path
from typing import Any

import pyarrow.compute as pc
import pytest
from conftest import require_data
from fault_helpers import (
    TOY_STAGE,
    copy_warehouse,
    duplicate_keys,
    kitchen_logs,
    prefect_api,
    readers_agree,
    replaced_partitions_with_several_files,
    run_child,
    run_nightly,
    run_pipeline,
    stage_statuses,
    start_forkserver,
    stray_files,
    toy_stage,
    warehouse_digest,
)

from tasks.stage_specs import STAGES
from tasks.warehouse.stages import stage_fingerprint
from tasks.warehouse.store import partition_dir, read_partition, read_table

KILLED = -signal.SIGKILL
N_FRAMES = 5
N_OBJECTS = 3

# (failpoint, stage killed, stages whose tables must be complete by then)
PIPELINE_KILLS = [
    ("stage:ingest:computed", "ingest", ()),
    ("write:scans:temp", "ingest", ()),
    ("stage:poses:computed", "poses", ("ingest",)),
    ("write:poses:temp", "poses", ("ingest",)),
    ("stage:deblur:computed", "deblur", ("ingest", "poses")),
    ("write:deblurred:temp", "deblur", ("ingest", "poses")),
    ("stage:segment:computed", "segment", ("ingest", "poses", "deblur")),
    ("write:segments:temp", "segment", ("ingest", "poses", "deblur")),
    ("stage:map:computed", "map", ("ingest", "poses", "deblur", "segment")),
    ("write:instances:temp", "map", ("ingest", "poses", "deblur", "segment")),
    ("stage:crops:computed", "crops", ("ingest", "poses", "deblur", "segment", "map")),
    ("write:crops:temp", "crops", ("ingest", "poses", "deblur", "segment", "map")),
]
_PERCEPTION = ("ingest", "poses", "deblur", "segment", "map", "crops")
_FRAMED = (*_PERCEPTION, "train", "framing")
NIGHTLY_KILLS = [
    ("write:models:temp", "train", _PERCEPTION),  # weights saved, registry row not yet
    ("write:models:renamed", "train", _PERCEPTION),  # registered, the run not yet recorded
    ("stage:framing:computed", "framing", (*_PERCEPTION, "train")),
    ("write:photo_framing:temp", "framing", (*_PERCEPTION, "train")),
    ("stage:embed:computed", "embed", _FRAMED),
    ("write:embeddings:temp", "embed", _FRAMED),
    ("stage:evaluate:computed", "evaluate", _FRAMED),
    ("write:eval_results:temp", "evaluate", _FRAMED),  # runs and ranks written
]
LEARN_TABLES = {"train": ("models",), "link": ("photos", "photo_links")}


def _tables_of(stages: tuple[str, ...]) -> set[str]:
    out: set[str] = set()
    for s in stages:
        out |= set(LEARN_TABLES.get(s) or STAGES[s].outputs)
    return out


@pytest.fixture(scope="module")
def api() -> str:
    start_forkserver()  # its imports overlap with the server's start
    return prefect_api()


@pytest.fixture(scope="module")
def logs_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    src = require_data("sevenscenes-redkitchen")
    return kitchen_logs(tmp_path_factory.mktemp("logs") / "logs", src, N_FRAMES)


def _photos_from_crops(warehouse: Path, out: Path) -> tuple[Path, Path]:
    """Train and query "photos" of the most often cropped instances, and manual links to them."""
    crops = read_table(warehouse, "crops")
    counts = pc.value_counts(crops["instance_id"]).to_pylist()
    chosen = sorted((c for c in counts if c["counts"] >= 3), key=lambda c: (-c["counts"],
                                                                        c["values"]))[:N_OBJECTS]
    assert len(chosen) == N_OBJECTS, counts
    lines = ["object_name,instance_id"]
    for c in chosen:
        inst = int(c["values"])
        rows = crops.filter(pc.equal(crops["instance_id"], inst))
        rows = rows.sort_by([("visible_px", "descending"), ("crop_id", "ascending")])
        jpegs = rows["jpeg"].to_pylist()[:3]
        for i, jpeg in enumerate(jpegs):
            split = "query" if i == 2 else "train"
            d = out / split / f"object{inst}"
            d.mkdir(parents=True, exist_ok=True)
            (d / f"{i}.jpg").write_bytes(jpeg)
        lines.append(f"object{inst},{inst}")
    links = out.parent / "links.csv"
    links.write_text("\n".join(lines) + "\n")
    return out, links


@pytest.fixture(scope="module")
def reference(api: str, logs_dir: Path, tmp_path_factory: pytest.TempPathFactory
              ) -> dict[str, Any]:
    """The uninterrupted runs: `run`, then `nightly` with photos of three mapped objects."""
    base = tmp_path_factory.mktemp("reference")
    wh = base / "wh"
    run_child(run_pipeline, api=api, error_dir=base, warehouse=wh, logs_dir=logs_dir)
    pipeline = warehouse_digest(wh)
    after_run = copy_warehouse(wh, base / "after-run")
    photos, links = _photos_from_crops(wh, base / "input" / "photos")
    run_child(run_nightly, api=api, error_dir=base, warehouse=wh, logs_dir=logs_dir,
              photos_dir=photos, links_csv=links)
    return {"wh": wh, "after_run": after_run, "pipeline": pipeline,
            "full": warehouse_digest(wh), "photos": photos, "links": links}


def _by_partition(digest: dict[str, list[tuple[str, str, int, str]]]
                  ) -> dict[str, dict[str, list[tuple[str, int, str]]]]:
    out: dict[str, dict[str, list[tuple[str, int, str]]]] = {}
    for table, parts in digest.items():
        for part, fp, rows, content in parts:
            out.setdefault(table, {}).setdefault(part, []).append((fp, rows, content))
    return out


def test_the_uninterrupted_run_is_clean(reference: dict[str, Any]) -> None:
    wh = reference["wh"]
    assert duplicate_keys(wh) == {}
    assert stray_files(wh) == []
    assert replaced_partitions_with_several_files(wh) == []
    counts = readers_agree(wh)
    for table in ("frames", "deblurred", "segments", "voxels", "instances", "crops", "photos",
                  "photo_links", "models", "photo_framing", "embeddings", "eval_runs",
                  "eval_ranks",
                  "eval_results"):  # every stage wrote something
        assert counts[table] > 0, table
    assert counts["frames"] == N_FRAMES
    assert read_table(wh, "photo_links").num_rows == N_OBJECTS
    assert not any(status == "failed" for _, status in stage_statuses(wh))


def _check_after_kill(
    wh: Path, point: str, reference: dict[str, Any], complete: set[str]
) -> None:
    if point.endswith(":temp"):  # it died holding a finished file under its temporary name
        assert any((wh / "tables" / point.split(":")[1]).rglob(".part-*.tmp")), point
    assert stray_files(wh) == []
    readers_agree(wh)
    assert duplicate_keys(wh) == {}
    want = _by_partition(reference["full"])
    got = _by_partition(warehouse_digest(wh))
    for table, parts in got.items():
        for part, files in parts.items():
            # no half partition: each present one is the uninterrupted run's, whole
            assert files == want.get(table, {}).get(part), (table, part)
    for table in complete:
        assert got.get(table, {}) == want.get(table, {}), f"{table} incomplete"


@pytest.fixture(scope="module")
def pipeline_wh(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("pipeline-kills") / "wh"


@pytest.mark.slow
@pytest.mark.parametrize(("point", "stage", "done"), PIPELINE_KILLS,
                         ids=[p for p, _, _ in PIPELINE_KILLS])
def test_run_killed_inside_a_stage(
    point: str, stage: str, done: tuple[str, ...], api: str, logs_dir: Path,
    reference: dict[str, Any], pipeline_wh: Path,
) -> None:
    code = run_child(run_pipeline, api=api, error_dir=pipeline_wh.parent, failpoint=point,
                     warehouse=pipeline_wh, logs_dir=logs_dir)
    assert code == KILLED
    _check_after_kill(pipeline_wh, point, reference, _tables_of(done))
    assert (stage, "done") not in stage_statuses(pipeline_wh)


@pytest.mark.slow
def test_rerun_after_the_pipeline_kills_equals_the_uninterrupted_run(
    api: str, logs_dir: Path, reference: dict[str, Any], pipeline_wh: Path
) -> None:
    assert run_child(run_pipeline, api=api, error_dir=pipeline_wh.parent,
                     warehouse=pipeline_wh, logs_dir=logs_dir) == 0
    assert warehouse_digest(pipeline_wh) == reference["pipeline"]
    assert duplicate_keys(pipeline_wh) == {}
    assert replaced_partitions_with_several_files(pipeline_wh) == []
    readers_agree(pipeline_wh)


@pytest.fixture(scope="module")
def nightly_wh(reference: dict[str, Any], tmp_path_factory: pytest.TempPathFactory) -> Path:
    return copy_warehouse(reference["after_run"], tmp_path_factory.mktemp("nightly-kills") / "wh")


@pytest.mark.slow
@pytest.mark.parametrize(("point", "stage", "done"), NIGHTLY_KILLS,
                         ids=[p for p, _, _ in NIGHTLY_KILLS])
def test_nightly_killed_inside_a_stage(
    point: str, stage: str, done: tuple[str, ...], api: str, logs_dir: Path,
    reference: dict[str, Any], nightly_wh: Path,
) -> None:
    code = run_child(run_nightly, api=api, error_dir=nightly_wh.parent, failpoint=point,
                     warehouse=nightly_wh, logs_dir=logs_dir, photos_dir=reference["photos"],
                     links_csv=reference["links"])
    assert code == KILLED
    _check_after_kill(nightly_wh, point, reference, _tables_of((*done, "link")))
    assert (stage, "done") not in stage_statuses(nightly_wh)


@pytest.mark.slow
def test_rerun_after_the_nightly_kills_equals_the_uninterrupted_run(
    api: str, logs_dir: Path, reference: dict[str, Any], nightly_wh: Path
) -> None:
    assert run_child(run_nightly, api=api, error_dir=nightly_wh.parent, warehouse=nightly_wh,
                     logs_dir=logs_dir, photos_dir=reference["photos"],
                     links_csv=reference["links"]) == 0
    assert warehouse_digest(nightly_wh) == reference["full"]
    assert duplicate_keys(nightly_wh) == {}
    assert replaced_partitions_with_several_files(nightly_wh) == []
    readers_agree(nightly_wh)


def test_a_replace_killed_before_the_old_file_is_removed_is_repaired(tmp_path: Path) -> None:
    """A re-run with changed parameters, killed between renaming its new file into place and
    removing the old one, leaves both files; the next run must not take that partition as
    current (whichever file sorts first) but rewrite it."""
    fps = {v: stage_fingerprint(TOY_STAGE, {}, {"version": v}, None) for v in (1, 2)}
    old, new = sorted(fps, key=lambda v: fps[v], reverse=True)  # new sorts first
    wh = tmp_path / "wh"
    assert run_child(toy_stage, error_dir=tmp_path, warehouse=wh, version=old) == 0
    code = run_child(toy_stage, error_dir=tmp_path, failpoint="write:poses:renamed",
                     warehouse=wh, version=new)
    assert code == KILLED
    values = {"env_id": "home", "log_id": "log"}
    assert len(list(partition_dir(wh, "poses", values).glob("part-*.parquet"))) == 2
    assert run_child(toy_stage, error_dir=tmp_path, warehouse=wh, version=new) == 0
    rows = read_partition(wh, "poses", values)
    assert rows.num_rows == 3 + new
    assert set(rows["fingerprint"].to_pylist()) == {fps[new]}
    assert duplicate_keys(wh) == {}
    statuses = [s for s in stage_statuses(wh) if s[0] == "toy"]
    assert statuses == [("toy", "done"), ("toy", "done")]
