"""The HTML report on a small warehouse written through the real table writers, and on an empty
one."""

from __future__ import annotations

import base64
import io
import json
import re
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pytest
from PIL import Image

from schemas.tables import get_spec
from tasks.locate.calibration import Calibration, calibration_path, save_calibration
from tasks.locate.threshold import RULE
from tasks.report import build_report, write_report
from tasks.warehouse.store import write_partition

ENV = "home"
MAP = "map-test"
TARGETS = {"mug": 2, "book": 5, "plant": 9}  # object name -> instance id
N_INSTANCES = 12
CROPS_PER_INSTANCE = 3
DIM = 16


def _default(field: pa.Field) -> Any:
    if field.nullable:
        return None
    t = field.type
    if pa.types.is_string(t):
        return "x"
    if pa.types.is_binary(t):
        return b""
    if pa.types.is_floating(t):
        return 0.0
    if pa.types.is_integer(t):
        return 0
    raise TypeError(f"no default for {field}")


def write(root: Path, name: str, n: int, *, replace: bool = True, **columns: Any) -> None:
    """Write ``n`` rows of a table: given columns (a list, or one value for every row), the
    other columns at a neutral value."""
    schema = get_spec(name).schema
    data = {}
    for field in schema:
        value = columns.pop(field.name) if field.name in columns else _default(field)
        data[field.name] = pa.array(value if isinstance(value, list) else [value] * n,
                                    field.type)
    assert not columns, f"unknown columns {sorted(columns)}"
    write_partition(root, name, pa.table(data), f"fp-{name}-{n}", replace=replace)


def jpeg(colour: tuple[int, int, int], size: int = 40) -> bytes:
    img = Image.new("RGB", (size, size), colour)
    img.paste((255 - colour[0], 255 - colour[1], 255 - colour[2]), (size // 4, size // 4,
                                                                     size // 2, size // 2))
    buf = io.BytesIO()
    img.save(buf, format="JPEG", quality=85)
    return buf.getvalue()


def colour_of(instance: int) -> tuple[int, int, int]:
    return (40 + 17 * instance % 200, 200 - 13 * instance % 180, 90 + 29 * instance % 160)


def stage_run(root: Path, stage: str, partition: dict[str, str], finished_ns: int,
              wall_s: float, params: dict[str, Any] | None = None) -> None:
    write(root, "stage_runs", 1, replace=False, env_id=ENV, stage=stage,
          partition_json=json.dumps(partition), params_json=json.dumps(params or {}),
          input_fingerprints_json="{}", status="done", finished_ns=finished_ns, wall_s=wall_s,
          detail_json="{}")


def eval_run(root: Path, run_id: str, method: str, model: str | None, created_ns: int,
             sr: float, mrr: float, ranks: list[int]) -> None:
    keys: dict[str, Any] = {"env_id": ENV, "run_id": run_id}
    write(root, "eval_runs", 1, **keys, method=method, model_version=model, deblur="none",
          link_source="ground_truth", map_version=MAP, input_fingerprints_json="{}",
          created_ns=created_ns)
    names = sorted(TARGETS)
    write(root, "eval_ranks", len(ranks), **keys, query_id=[f"q-{n}" for n in names],
          object_name=names, true_instance=[TARGETS[n] for n in names],
          best_instance=[TARGETS[n] for n in names], score_true=0.5, rank=ranks, n_ties=0)
    write(root, "eval_results", 1, **keys, method=method, deblur="none", n_queries=len(ranks),
          sr=sr, mrr=mrr, mr=1 / mrr, mean_rank=float(np.mean(ranks)), n_tied_queries=1)
    stage_run(root, "evaluate", keys, created_ns, wall_s=12.5)


def embed(root: Path, model: str, crop_ids: list[str], crop_inst: list[int],
          aligned: bool) -> None:
    """Crops near their instance's direction; photos near their object's instance when
    ``aligned``, else in a separate cluster (a domain gap)."""
    rng = np.random.default_rng(len(model))
    centres = rng.standard_normal((N_INSTANCES, DIM))
    crops = centres[crop_inst] + 0.1 * rng.standard_normal((len(crop_ids), DIM))
    names = sorted(TARGETS)
    photo_ids = [f"q-{n}" for n in names] + [f"t-{n}" for n in names]
    photos = centres[[TARGETS[n] for n in names] * 2] + 0.2 * rng.standard_normal((6, DIM))
    if not aligned:
        photos += 3.0
    vecs = np.concatenate([crops, photos])
    vecs /= np.linalg.norm(vecs, axis=1, keepdims=True)
    n = len(vecs)
    write(root, "embeddings", n, env_id=ENV, model_version=model, map_version=MAP,
          item_kind=["crop"] * len(crop_ids) + ["photo"] * 6, item_id=crop_ids + photo_ids,
          vector=[v.astype(np.float32).tolist() for v in vecs])


def build_warehouse(root: Path) -> None:
    inst = list(range(N_INSTANCES))
    write(root, "instances", N_INSTANCES, env_id=ENV, map_version=MAP, instance_id=inst,
          voxel_count=50, cx=[0.3 * i for i in inst], cy=[0.2 * (i % 4) for i in inst],
          cz=0.5, n_observations=4)
    occupied = [(ix, iy, iz) for ix in range(-2, 40) for iy in range(-2, 20) for iz in (0, 3)
                if iz == 0 or (ix % 9 == 0)]
    free = [(ix, iy, 2) for ix in range(0, 38) for iy in range(0, 18) if ix % 9]
    vox = occupied + free
    write(root, "voxels", len(vox), env_id=ENV, map_version=MAP,
          layer=["occupied"] * len(occupied) + ["free"] * len(free), voxel_size=0.1,
          ix=[v[0] for v in vox], iy=[v[1] for v in vox], iz=[v[2] for v in vox])
    crop_inst = [i for i in inst for _ in range(CROPS_PER_INSTANCE)]
    crop_ids = [f"c{i:02d}-{k}" for i in inst for k in range(CROPS_PER_INSTANCE)]
    write(root, "crops", len(crop_ids), robot_id="r0", env_id=ENV, log_id="log0",
          map_version=MAP, deblur="none", crop_id=crop_ids, instance_id=crop_inst,
          frame_idx=list(range(len(crop_ids))), x1=[40 + 3 * i for i in crop_inst], y1=40,
          visible_px=1000, blur_score=[50.0 + 7 * k for k in range(len(crop_ids))],
          jpeg=[jpeg(colour_of(i)) for i in crop_inst])
    write(root, "frames", 8, robot_id="r0", env_id=ENV, log_id="log0",
          frame_idx=list(range(8)), blur_score=[80.0 + 25 * k for k in range(8)],
          rgb_format="jpeg", rgb=jpeg((128, 128, 128)))
    for name, i in TARGETS.items():
        write(root, "photos", 2, env_id=ENV, photo_id=[f"q-{name}", f"t-{name}"],
              object_name=name, split=["query", "train"], source_path=f"{name}.jpg",
              width=40, height=40, image_jpeg=jpeg(colour_of(i)), original=b"")
    write(root, "photo_links", len(TARGETS), env_id=ENV, map_version=MAP,
          object_name=list(TARGETS), instance_id=list(TARGETS.values()),
          link_source="ground_truth", confidence=1.0)
    curve = [{"epoch": e, "lr": 0.01, "total": 2.0 / (e + 1), "sim": -0.5 - 0.1 * e,
              "ce": 1.5 / (e + 1), "domain": 0.7, "reversal_weight": 0.1 * e} for e in range(4)]
    write(root, "models", 1, env_id=ENV, model_version="crossia-v1", method="crossia",
          shots=5, backbone="efficientnet_lite0", hyperparams_json="{}", seed=0,
          input_fingerprints_json=json.dumps({"map_version": MAP}),
          curve_json=json.dumps(curve), wall_s=30.0, weights_path="w.pt", created_ns=5)
    embed(root, "pretrained", crop_ids, crop_inst, aligned=False)
    embed(root, "crossia-v1", crop_ids, crop_inst, aligned=True)
    stage_run(root, "map", {"env_id": ENV, "map_version": MAP}, 1, 3.0, {"deblur": "none"})
    eval_run(root, "sift-old", "sift", None, 10, sr=0.1111, mrr=0.2222, ranks=[9, 4, 5])
    eval_run(root, "sift-new", "sift", None, 20, sr=0.3333, mrr=0.4444, ranks=[1, 4, 5])
    eval_run(root, "pretrained-a", "pretrained", "pretrained", 30, sr=0.6667, mrr=0.7778,
             ranks=[1, 1, 3])
    eval_run(root, "crossia-a", "crossia", "crossia-v1", 40, sr=0.9999, mrr=0.9876,
             ranks=[1, 1, 1])
    save_calibration(calibration_path(root, ENV, "crossia-v1"), Calibration(
        threshold=0.6125, precision=0.8125, recall=0.9375, absent_precision=0.9231,
        absent_recall=0.75, n_in_map=16, n_not_in_map=16, top1_accuracy=0.6875,
        n_calibration=16, rule=RULE, seed=0, model_version="crossia-v1", map_version=MAP,
        deblur="none", fingerprint="fp-cal", created_ns=50))
    save_calibration(calibration_path(root, ENV, "pretrained"), Calibration(
        threshold=0.5, precision=0.5, recall=0.5, absent_precision=0.5, absent_recall=0.5,
        n_in_map=2, n_not_in_map=2, top1_accuracy=0.5, n_calibration=2, rule=RULE, seed=0,
        model_version="pretrained", map_version="map-older", deblur="none",
        fingerprint="fp-old", created_ns=40))


@pytest.fixture(scope="module")
def warehouse(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("report-wh")
    build_warehouse(root)
    return root


def _images(html: str) -> list[bytes]:
    return [base64.b64decode(m) for m in re.findall(r'src="data:image/png;base64,([^"]+)"', html)]


def test_report_has_metrics_sections_and_embedded_images(warehouse: Path) -> None:
    report = build_report(warehouse, ENV)
    html = report.path.read_text()
    assert report.path.parent == warehouse / "reports" / ENV
    assert re.fullmatch(r"report-\d{8}T\d{6}Z\.html", report.path.name)
    assert (report.path.parent / "report-latest.html").read_text() == html
    assert report.map_version == MAP
    # newest run per method: the old SIFT run is left out
    assert [r.run_id for r in report.metrics] == ["sift-new", "pretrained-a", "crossia-a"]
    for number in ("0.333", "0.444", "0.667", "0.778", "1.000", "0.988", "1.013", "1.286", "12.5"):
        assert f">{number}<" in html, number
    assert "0.111" not in html and "sift-old" not in html
    for label in ("SIFT matching", "Pretrained encoder (ImageNet)", "CrossIA", "ground_truth"):
        assert label in html
    for anchor in ("metrics", "curves", "latent", "retrieval", "map", "quality"):
        assert f'<section id="{anchor}">' in html
    locate = html[html.index('<section id="locate">'):html.index('<section id="map">')]
    for number in ("0.613", "0.812", "0.938", "0.923", "0.750", "0.688"):
        assert f">{number}<" in locate, number
    assert "crossia-v1" in locate
    assert locate.count("<tr>") == 2  # header + CrossIA: the other map's calibration is left out
    assert "no data" not in html.lower() and "yet." not in html
    images = _images(html)
    # 4 figures + 3 queries x (query photo + 5 results)
    assert len(images) == 4 + 3 * 6
    for png in images:
        with Image.open(io.BytesIO(png)) as im:
            assert im.format == "PNG" and im.width > 20
    assert "http://" not in html and "https://" not in html  # self-contained
    assert report.seconds < 20


def test_retrieval_grid_marks_the_correct_instance(warehouse: Path) -> None:
    html = write_report(warehouse, ENV, out=warehouse / "out" / "r.html").read_text()
    grid = html[html.index('<section id="retrieval">'):html.index('<section id="map">')]
    assert "crossia-v1" in grid  # the best model by MRR
    assert grid.count('class="tile query"') == 3
    # embeddings put each photo next to its own instance: the first result is correct
    assert grid.count('class="tile correct"') == 3
    for name, inst in TARGETS.items():
        assert f"#{inst} {name}" in grid
    assert "(run: 1)" in grid


def test_run_ids_and_ground_truth(warehouse: Path, tmp_path: Path) -> None:
    gt = tmp_path / "gt"
    gt.mkdir()
    (gt / "objects.json").write_text(json.dumps(
        [{"name": n, "is_target": True, "centre": [0.3 * i, 0.1, 0.5]} for n, i in TARGETS.items()]
        + [{"name": "table", "is_target": False, "centre": [1.0, 1.0, 0.4]}]))
    report = build_report(warehouse, ENV, run_ids=["sift-old"], out=tmp_path / "r.html",
                          ground_truth=tmp_path)
    html = report.path.read_text()
    assert [r.run_id for r in report.metrics] == ["sift-old"]
    assert ">0.111<" in html and ">0.333<" not in html
    assert "3 ground-truth target centres" in html
    assert not (warehouse / "reports" / ENV / "r.html").exists()
    with pytest.raises(ValueError, match="no-such-run"):
        write_report(warehouse, ENV, run_ids=["no-such-run"], out=tmp_path / "x.html")


def test_empty_warehouse_still_gives_a_report(tmp_path: Path) -> None:
    path = write_report(tmp_path, ENV)
    html = path.read_text()
    assert path.exists() and (path.parent / "report-latest.html").exists()
    for message in ("No evaluation runs yet.", "No trained models yet.",
                    "No embeddings of the current map yet.", "No map yet.",
                    "No frames or crops yet."):
        assert message in html
    assert 'id="retrieval"' in html and _images(html) == []
    assert not list(path.parent.glob(".*.tmp"))


def test_prefect_task_publishes_artifacts(warehouse: Path, tmp_path: Path,
                                          monkeypatch: pytest.MonkeyPatch) -> None:
    from tasks.report import task as report_task_module

    published: dict[str, Any] = {}

    def markdown(markdown: str, key: str, description: str) -> None:
        published["markdown"] = (markdown, key)

    def table(table: list[dict[str, Any]], key: str, description: str) -> None:
        published["table"] = (table, key)

    monkeypatch.setattr(report_task_module, "create_markdown_artifact", markdown)
    monkeypatch.setattr(report_task_module, "create_table_artifact", table)
    out = tmp_path / "report.html"
    result = report_task_module.report_task.fn(warehouse, ENV, out=out)
    assert result["path"] == str(out) and out.exists()
    text, key = published["markdown"]
    assert key == "report-home" and out.resolve().as_uri() in text
    assert "| CrossIA | – | none | 1.000 | 0.988 |" in text
    rows, key = published["table"]
    assert key == "metrics-home"
    assert [r["run_id"] for r in rows] == ["sift-new", "pretrained-a", "crossia-a"]
    assert rows[-1]["sr"] == pytest.approx(0.9999) and rows[-1]["wall_s"] == 12.5
