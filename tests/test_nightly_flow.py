"""The nightly flow end to end on a real 7-Scenes log with user photos and manual links, then
the retrain-on-new-photos flow after one photo is added: what recomputes and what stays cached."""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any

import pytest
from conftest import require_data
from PIL import Image, ImageOps

from flows.nightly import nightly_flow
from flows.retrain import photos_changed, retrain_flow
from flows.run import run_flow
from tasks.datasets import load_env_data
from tasks.encoders.versions import PRETRAINED
from tasks.evaluate.task import evaluate_task
from tasks.logs.discover import discover_logs
from tasks.logs.fixtures import sevenscenes_to_log
from tasks.photos.task import photos_add_task
from tasks.warehouse.catalog import connect
from tasks.warehouse.status import stage_status
from tasks.warehouse.store import read_partition, read_table, write_partition

ENV = "home"
TINY_TRAINING = {"epochs": 1, "input_size": 64, "augment_copies": 1}
PERCEPTION = ("ingest", "poses", "segment", "map", "crops")


@pytest.fixture(scope="module")
def logs_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("logs")
    sevenscenes_to_log(require_data("sevenscenes-redkitchen"), out / "kitchen.bag", "ros1",
                       with_tf=True, n_frames=45, compressed=True)
    return out


def _nightly(warehouse: Path, logs: Path, photos: Path, links: Path) -> dict[str, Any]:
    return nightly_flow(
        warehouse=warehouse,
        logs_dir=logs,
        photos_dir=photos,
        links_csv=links,
        robot_id="robot",
        env_id=ENV,
        train_overrides=TINY_TRAINING,
        sift_keypoints=100,
        progress=False,
    )


def _photographed_objects(warehouse: Path, out: Path) -> Path:
    """Phone photos of the three instances with most crops (their crops, enlarged; queries
    mirrored) and the CSV that links each object to its instance."""
    crops = read_table(warehouse, "crops", columns=["instance_id", "crop_id", "jpeg"])
    counts = crops.group_by("instance_id").aggregate([("crop_id", "count")])
    top = sorted(zip(counts["crop_id_count"].to_pylist(), counts["instance_id"].to_pylist(),
                     strict=True), reverse=True)[:3]
    rows = ["object_name,instance_id"]
    for _, instance in top:
        name = f"object_{instance}"
        rows.append(f"{name},{instance}")
        mine = [j for i, j in zip(crops["instance_id"].to_pylist(), crops["jpeg"].to_pylist(),
                                  strict=True) if i == instance]
        for k, jpeg in enumerate(mine[:6]):
            split = "train" if k < 3 else "query"
            img = Image.open(io.BytesIO(jpeg)).convert("RGB").resize((160, 160))
            if split == "query":
                img = ImageOps.mirror(img)
            (out / split / name).mkdir(parents=True, exist_ok=True)
            img.save(out / split / name / f"{k}.jpg", quality=92)
    links = out.parent / "links.csv"
    links.write_text("\n".join(rows) + "\n")
    return links


def _computed(warehouse: Path) -> dict[str, int]:
    """Stage name -> how many times it computed (cache hits are recorded as 'cached')."""
    con = connect(warehouse)
    try:
        rows = con.execute(
            "SELECT stage, count(*) FROM stage_runs WHERE status = 'done' GROUP BY stage"
        ).fetchall()
    finally:
        con.close()
    return {str(s): int(n) for s, n in rows}


def _count(warehouse: Path, sql: str) -> int:
    con = connect(warehouse)
    try:
        row = con.execute(sql).fetchone()
    finally:
        con.close()
    assert row is not None
    return int(row[0])


@pytest.fixture(scope="module")
def nightly(logs_dir: Path, tmp_path_factory: pytest.TempPathFactory
            ) -> tuple[Path, Path, Path, dict[str, Any]]:
    warehouse = tmp_path_factory.mktemp("wh")
    run_flow(warehouse=warehouse, logs=discover_logs(logs_dir, "robot", ENV), progress=False)
    photos = tmp_path_factory.mktemp("user") / "photos"
    links = _photographed_objects(warehouse, photos)
    return warehouse, photos, links, _nightly(warehouse, logs_dir, photos, links)


def test_nightly_runs_every_stage_and_writes_a_report(
    nightly: tuple[Path, Path, Path, dict[str, Any]],
) -> None:
    warehouse, _, _, summary = nightly
    env = summary["envs"][ENV]
    assert env["links"]["linked"] == 3 and env["links"]["link_source"] == ["manual"]
    assert [e["method"] for e in env["evaluations"]] == ["sift", "pretrained", "crossia"]
    assert Path(env["report"]["path"]).is_file()
    assert Path(summary["summary_file"]).is_file()
    calibration = env["locate_calibration"][0]
    assert calibration["model_version"] == env["models"]["crossia"]["model_version"]
    assert _count(warehouse, "SELECT count(*) FROM eval_results") == 3
    cache = {r["stage"]: r["cache"] for r in stage_status(warehouse)}
    for stage in ("ingest", "poses", "segment", "map", "crops", "train", "embed", "evaluate"):
        assert cache[stage] == "current", (stage, cache[stage])
    computed = _computed(warehouse)
    for stage in ("ingest", "poses", "segment", "map", "crops", "train", "embed", "evaluate",
                  "report"):
        assert computed.get(stage, 0) >= 1, stage


def test_second_nightly_recomputes_nothing(
    nightly: tuple[Path, Path, Path, dict[str, Any]], logs_dir: Path
) -> None:
    warehouse, photos, links, first = nightly
    before = _computed(warehouse)
    again = _nightly(warehouse, logs_dir, photos, links)
    assert _computed(warehouse) == before
    assert again["envs"][ENV]["report"]["cached"]
    assert again["envs"][ENV]["report"]["path"] == str(
        Path(first["envs"][ENV]["report"]["path"]).with_name("report-latest.html"))
    assert (again["envs"][ENV]["models"]["crossia"]["model_version"]
            == first["envs"][ENV]["models"]["crossia"]["model_version"])
    assert not photos_changed(warehouse, ENV)
    assert retrain_flow(warehouse=warehouse, train_overrides=TINY_TRAINING) == {
        ENV: {"retrained": False}}


def test_one_more_photo_retrains_and_reevaluates_only(
    nightly: tuple[Path, Path, Path, dict[str, Any]],
) -> None:
    warehouse, photos, _, first = nightly
    before = _computed(warehouse)
    models = _count(warehouse, "SELECT count(*) FROM models")
    runs = _count(warehouse, "SELECT count(*) FROM eval_runs")
    target = sorted(p for p in (photos / "train").iterdir() if p.is_dir())[0]
    shot = sorted(target.iterdir())[0]
    with Image.open(shot) as img:  # the same object from a new angle: a new photo
        img.rotate(20, expand=True).save(target / "extra.jpg", quality=90)
    added = photos_add_task.fn(warehouse, ENV, photos)
    assert added["added"] == 1

    assert photos_changed(warehouse, ENV)
    out = retrain_flow(warehouse=warehouse, train_overrides=TINY_TRAINING)
    assert out[ENV]["retrained"]
    new_version = out[ENV]["model"]["model_version"]
    assert new_version != first["envs"][ENV]["models"]["crossia"]["model_version"]
    assert _count(warehouse, "SELECT count(*) FROM models") == models + 1
    assert _count(warehouse, "SELECT count(*) FROM eval_runs") == runs + 1
    assert _count(
        warehouse, f"SELECT count(*) FROM eval_runs WHERE model_version = '{new_version}'") == 1
    after = _computed(warehouse)
    for stage in PERCEPTION:
        assert after.get(stage, 0) == before.get(stage, 0), f"{stage} recomputed"
    assert after["train"] == before["train"] + 1
    assert not photos_changed(warehouse, ENV)


def test_an_evaluation_follows_the_embeddings_it_reads(
    nightly: tuple[Path, Path, Path, dict[str, Any]],
) -> None:
    """The pretrained encoder's version never changes, its embeddings may (new embedding
    code): then its evaluation is a new run, not the cached one. Last in the module: it
    leaves the pretrained embeddings rewritten."""
    warehouse = nightly[0]
    data = load_env_data(warehouse, ENV, "none")

    def evaluate() -> dict[str, Any]:
        return evaluate_task.fn(warehouse, ENV, "pretrained", PRETRAINED, None, "none", 100,
                                False, False)

    evaluate()  # current after the photo the previous test added
    before = evaluate()
    assert before["cached"]
    values = {"env_id": ENV, "model_version": PRETRAINED, "map_version": data.map_version}
    embeddings = read_partition(warehouse, "embeddings", values)
    write_partition(warehouse, "embeddings", embeddings, "embeddings-of-other-code")
    after = evaluate()
    assert not after["cached"] and after["run_id"] != before["run_id"]
    assert evaluate()["cached"]
