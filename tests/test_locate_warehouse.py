"""locate_photo end to end on a small warehouse built from real components.

The map has four instances on a 3 m x 3 m floor (one of them on a shelf beyond the floor's
edge, so it has no goal), two crops each of a drawn pattern, and two query photos of each
linked object. A fifth object (a checkerboard) was never mapped. Embeddings come from the real
pretrained EfficientNet-Lite0.
"""

from __future__ import annotations

import json
import math
import shutil
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pytest
import torch
from numpy.typing import NDArray

from tasks.datasets import load_env_data
from tasks.encoders import build_encoder, embed_images, embed_photos, framing_stage
from tasks.encoders import task as encoders_task
from tasks.encoders.framing import reference_encoder
from tasks.encoders.task import embed_task
from tasks.encoders.versions import PRETRAINED, PRETRAINED_SIZE, read_embeddings
from tasks.frame_codec import decode_rgb
from tasks.locate import calibrate_threshold, calibration_path, load_calibration, locate_photo
from tasks.locate.calibration import calibration_fingerprint
from tasks.locate.context import LocateContext, resolve_model_version
from tasks.mapping.config import MapConfig
from tasks.mapping.instance_map import InstanceMap
from tasks.mapping.persist import load_map, map_tables
from tasks.photos.folder import photos_table, scan_photo_folder
from tasks.photos.links import link_by_ground_truth, links_table
from tasks.photos.loading import load_photo
from tasks.photos.task import merge_photos
from tasks.registry import ModelRecord, register_model
from tasks.warehouse.stages import StageKey, StageOutcome, record_stage_run
from tasks.warehouse.store import read_partition, read_table, write_partition

ENV = "home"
MAP_VERSION = "map-test"
FP = "f" * 64
CONFIG = MapConfig()
# instance id -> (pattern, centre x, centre y, height); instance 4 stands on a shelf off the floor
INSTANCES = {1: ("circle", 1.0, 0.0, 0.3), 2: ("square", -1.0, 0.6, 0.4),
             3: ("stripes", 0.0, -1.0, 0.25), 4: ("ellipse", 2.6, 2.6, 0.3)}
ABSENT = "checker"
COLOURS = {"circle": ((40, 40, 40), (255, 0, 0)), "square": ((230, 230, 230), (0, 0, 255)),
           "stripes": ((30, 90, 200), (255, 255, 0)), "ellipse": ((200, 180, 40), (0, 255, 255)),
           "checker": ((20, 140, 60), (255, 0, 255))}


def draw(pattern: str, rng: np.random.Generator) -> np.ndarray:
    """A 160 px drawing of one pattern, shifted, scaled and lit a little differently each time."""
    back, fore = COLOURS[pattern]
    img = np.full((160, 160, 3), back, np.uint8)
    cx, cy = (80 + int(v) for v in rng.integers(-10, 11, 2))
    r = int(45 * rng.uniform(0.85, 1.15))
    if pattern == "circle":
        cv2.circle(img, (cx, cy), r, fore, -1)
    elif pattern == "square":
        cv2.rectangle(img, (cx - r, cy - r), (cx + r, cy + r), fore, -1)
    elif pattern == "stripes":
        for x in range(cx % 16, 160, 16):
            cv2.line(img, (x, 0), (x, 159), fore, 5)
    elif pattern == "ellipse":
        cv2.ellipse(img, (cx, cy), (r, r // 2), 30, 0, 360, fore, -1)
    else:
        for i in range(0, 160, 20):
            for j in range(0, 160, 20):
                if (i // 20 + j // 20) % 2:
                    img[i:i + 20, j:j + 20] = fore
    lit = img.astype(np.float64) * rng.uniform(0.8, 1.2) + rng.normal(0, 8, img.shape)
    return np.clip(lit, 0, 255).astype(np.uint8)


def write_image(path: Path, rgb: np.ndarray) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    assert cv2.imwrite(str(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))


def jpeg(rgb: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR),
                           [cv2.IMWRITE_JPEG_QUALITY, 95])
    assert ok
    return buf.tobytes()


def _box(lo: Sequence[float], hi: Sequence[float], size: float) -> NDArray[np.int32]:
    """Voxel indices of the cells (edge ``size``) covering the box from lo to hi."""
    axes = [np.arange(math.floor(a / size), math.ceil(b / size))
            for a, b in zip(lo, hi, strict=True)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3).astype(np.int32)


def synthetic_map() -> InstanceMap:
    """Floor voxels at level 0 over [-1.5, 1.5)^2; each instance a box of instance voxels over
    occupied columns that block the floor under it."""
    occ, vs = CONFIG.occupancy_voxel, CONFIG.voxel_size
    occupied = [_box((-1.5, -1.5, 0.0), (1.5, 1.5, occ), occ)]
    inst_ijk, inst_ids = [], []
    for inst, (_, x, y, height) in INSTANCES.items():
        lo, hi = (x - 0.1, y - 0.1, occ), (x + 0.1, y + 0.1, occ + height)
        occupied.append(_box(lo, hi, occ))
        box = _box(lo, hi, vs)
        inst_ijk.append(box)
        inst_ids.append(np.full(len(box), inst, np.int32))
    ijk = np.concatenate(inst_ijk)
    occupied_ijk = np.unique(np.concatenate(occupied), axis=0)
    arrays: dict[str, NDArray[np.generic]] = {
        "voxel_size": np.array([vs]), "occupancy_voxel": np.array([occ]),
        "instance_ijk": ijk, "instance_ids": np.concatenate(inst_ids),
        "instance_points": ((ijk + 0.5) * vs).astype(np.float32),
        "occupied_ijk": occupied_ijk.astype(np.int32),
        "occupied_hits": np.ones(len(occupied_ijk), np.int32),
        "summary_ids": np.array(sorted(INSTANCES), np.int32),
        "summary_observations": np.full(len(INSTANCES), 5, np.int32),
    }
    return InstanceMap.from_arrays(arrays, CONFIG)


def crops_table(rng: np.random.Generator) -> tuple[pa.Table, dict[str, bytes]]:
    rows: list[dict[str, object]] = []
    sources: dict[str, bytes] = {}
    for inst, (pattern, *_) in INSTANCES.items():
        for j in range(2):
            crop_id = f"c{inst}-{j}"
            sources[crop_id] = jpeg(draw(pattern, rng))
            rows.append({
                "robot_id": "r1", "env_id": ENV, "log_id": "log0", "map_version": MAP_VERSION,
                "deblur": "none", "crop_id": crop_id, "frame_idx": inst * 10 + j,
                "stamp_ns": inst * 10 + j, "instance_id": inst, "x0": 0, "y0": 0, "x1": 160,
                "y1": 160, "visible_px": 160 * 160, "blur_score": None,
                "jpeg": sources[crop_id], "fingerprint": FP,
            })
    return pa.Table.from_pylist(rows), sources


def build_warehouse(root: Path, photo_dir: Path) -> dict[str, bytes]:
    """The warehouse; returns the crops' JPEG bytes by crop id."""
    rng = np.random.default_rng(7)
    values = {"env_id": ENV, "map_version": MAP_VERSION}
    voxels, instances = map_tables(synthetic_map(), ENV, MAP_VERSION, FP)
    write_partition(root, "voxels", voxels, FP)
    write_partition(root, "instances", instances, FP)
    record_stage_run(root, StageKey(ENV), StageOutcome("map", FP, cached=False),
                     {**CONFIG.model_dump(mode="json"), "deblur": "none"}, {}, None,
                     time.time_ns(), partition=values)
    crops, sources = crops_table(rng)
    write_partition(root, "crops", crops, FP)
    for inst, (pattern, *_) in INSTANCES.items():
        for j in range(2):
            write_image(photo_dir / "query" / pattern / f"q{inst}-{j}.png", draw(pattern, rng))
    entries = scan_photo_folder(photo_dir)
    merge_photos(root, ENV, photos_table(entries, ENV, "", time.time_ns()).table)
    links = link_by_ground_truth({p: inst for inst, (p, *_) in INSTANCES.items()})
    write_partition(root, "photo_links", links_table(links, ENV, MAP_VERSION, FP), FP)
    return sources


def write_embeddings(root: Path, kinds: list[str], ids: list[str], vecs: np.ndarray) -> None:
    """Embeddings rows as `bridgenav embed` writes them (appended beside earlier ones)."""
    n = len(ids)
    write_partition(root, "embeddings", pa.table({
        "robot_id": pa.nulls(n, pa.string()), "env_id": [ENV] * n,
        "model_version": [PRETRAINED] * n, "map_version": [MAP_VERSION] * n,
        "item_kind": kinds, "item_id": ids, "vector": [v.tolist() for v in vecs],
        "fingerprint": [FP] * n,
    }), FP, replace=False)


@dataclass(frozen=True)
class Built:
    plain: Path  # no embeddings stored
    embedded: Path  # the same with the pretrained embeddings of crops and photos stored
    crop_jpegs: dict[str, bytes]


@pytest.fixture(scope="module")
def built(tmp_path_factory: pytest.TempPathFactory) -> Built:
    base = tmp_path_factory.mktemp("locate")
    crop_jpegs = build_warehouse(base / "plain", base / "photos")
    shutil.copytree(base / "plain", base / "embedded")
    ctx = LocateContext(base / "embedded", ENV, PRETRAINED, "none")
    crops, photos = ctx.data.crops, ctx.data.photos
    ids = photos["photo_id"].to_pylist()
    vecs = np.concatenate([ctx.crop_vectors, ctx.vectors(ids, lambda: ctx.data.photo_jpegs(ids))])
    write_embeddings(base / "embedded", ["crop"] * crops.num_rows + ["photo"] * photos.num_rows,
                     crops["crop_id"].to_pylist() + photos["photo_id"].to_pylist(), vecs)
    return Built(base / "plain", base / "embedded", crop_jpegs)


@pytest.fixture()
def warehouse(built: Built, tmp_path: Path) -> Path:
    """A private copy of the embedded warehouse, so tests that add data do not meet."""
    shutil.copytree(built.embedded, tmp_path / "warehouse")
    return tmp_path / "warehouse"


def test_photo_of_a_crop_source_finds_its_instance_and_a_free_goal(
    built: Built, tmp_path: Path
) -> None:
    """Without stored embeddings: they are computed, and the calibration is made and stored."""
    warehouse = tmp_path / "warehouse"
    shutil.copytree(built.plain, warehouse)
    photo = tmp_path / "square.jpg"
    photo.write_bytes(built.crop_jpegs["c2-0"])  # the very image crop c2-0 holds
    result = locate_photo(warehouse, ENV, photo)

    assert (result.in_map, result.instance_id, result.top[0].instance_id) == (True, 2, 2)
    assert result.top[0].object_name == "square"
    # The object fills the photo, so it is embedded whole (a close-up), not by its centre
    # squares, and meets its own crop exactly.
    encoder = build_encoder("efficientnet_lite0")
    centre = embed_photos(encoder, [load_photo(photo).rgb], size=PRETRAINED_SIZE)[0]
    as_crop = embed_images(encoder, [decode_rgb(built.crop_jpegs["c2-0"])], size=PRETRAINED_SIZE)
    assert result.top[0].score == pytest.approx(1.0, abs=1e-4)
    assert float(centre @ as_crop[0]) < 0.99
    assert result.top[0].score > result.top[1].score + 0.05
    assert [c.score for c in result.top] == sorted((c.score for c in result.top), reverse=True)
    assert len(result.top) == len(INSTANCES)  # fewer instances than top_k
    assert (result.model_version, result.map_version) == (PRETRAINED, MAP_VERSION)
    assert result.embeddings == "computed"

    values = {"env_id": ENV, "map_version": MAP_VERSION}
    m = load_map(read_partition(warehouse, "voxels", values),
                 read_partition(warehouse, "instances", values), CONFIG)
    centroid = next(s.centroid for s in m.instances() if s.instance_id == 2)
    assert result.centroid == pytest.approx(centroid)
    goal = result.goal
    assert goal is not None
    assert math.hypot(goal.x - centroid[0], goal.y - centroid[1]) <= 1.0
    grid = m.floor_grid()
    cell = (math.floor(goal.x / grid.cell) - grid.origin_ij[0],
            math.floor(goal.y / grid.cell) - grid.origin_ij[1])
    assert grid.free[cell]
    assert goal.z == pytest.approx(grid.floor_z) == pytest.approx(m.floor_z())
    facing = math.atan2(centroid[1] - goal.y, centroid[0] - goal.x)
    assert goal.yaw == pytest.approx(facing)

    stored = load_calibration(calibration_path(warehouse, ENV, PRETRAINED))
    assert stored is not None and result.threshold == stored.threshold
    d = json.loads(json.dumps(result.to_dict()))
    assert d["goal"]["yaw"] == pytest.approx(goal.yaw)
    assert d["top"][0] == {"instance_id": 2, "score": pytest.approx(result.top[0].score),
                           "object_name": "square"}
    assert d["query_sha256"] == result.query_sha256 and len(result.query_sha256) == 64


def test_object_never_mapped_is_not_in_the_map(warehouse: Path, tmp_path: Path) -> None:
    photo = tmp_path / "checker.png"
    write_image(photo, draw(ABSENT, np.random.default_rng(3)))
    result = locate_photo(warehouse, ENV, photo, top_k=2)
    assert not result.in_map
    assert result.top[0].score < result.threshold
    assert (result.instance_id, result.centroid, result.goal) == (None, None, None)
    assert len(result.top) == 2
    assert result.reason.startswith("not in the map")


def test_object_whose_instance_was_removed_is_not_in_the_map(
    built: Built, warehouse: Path, tmp_path: Path
) -> None:
    """Instance 3 (stripes) loses its crops and its link; its own crop image no longer passes."""
    values = {"env_id": ENV, "map_version": MAP_VERSION, "log_id": "log0"}
    crops = read_partition(warehouse, "crops", values)
    kept = crops.filter(pc.not_equal(crops["instance_id"], 3))
    write_partition(warehouse, "crops", kept.set_column(
        kept.schema.get_field_index("fingerprint"), "fingerprint",
        pa.array(["e" * 64] * kept.num_rows)), "e" * 64)
    links = link_by_ground_truth({p: i for i, (p, *_) in INSTANCES.items() if i != 3})
    write_partition(warehouse, "photo_links", links_table(links, ENV, MAP_VERSION, FP), FP)
    photo = tmp_path / "stripes.jpg"
    photo.write_bytes(built.crop_jpegs["c3-0"])

    result = locate_photo(warehouse, ENV, photo)
    assert not result.in_map and result.goal is None
    assert 3 not in [c.instance_id for c in result.top]
    assert result.embeddings == "stored"
    cal = load_calibration(calibration_path(warehouse, ENV, PRETRAINED))
    assert cal is not None and cal.n_calibration + cal.n_in_map == 6  # two photos x 3 objects


def test_instance_without_free_floor_nearby_has_no_goal(
    built: Built, warehouse: Path, tmp_path: Path
) -> None:
    photo = tmp_path / "ellipse.jpg"
    photo.write_bytes(built.crop_jpegs["c4-1"])
    result = locate_photo(warehouse, ENV, photo)
    assert (result.in_map, result.instance_id) == (True, 4)
    assert result.centroid is not None and result.goal is None
    assert "no reachable free floor within 1.0 m" in result.reason


def test_calibration_is_stored_reused_and_redone_when_photos_change(
    warehouse: Path, tmp_path: Path
) -> None:
    cal = calibrate_threshold(warehouse, ENV, PRETRAINED, "none", seed=1)
    assert (cal.n_calibration, cal.n_in_map, cal.n_not_in_map) == (4, 4, 4)
    assert (cal.precision, cal.recall, cal.absent_recall) == (1.0, 1.0, 1.0)
    assert cal.top1_accuracy == 1.0
    path = calibration_path(warehouse, ENV, PRETRAINED)
    assert load_calibration(path) == cal

    photo = tmp_path / "q.png"
    write_image(photo, draw("circle", np.random.default_rng(11)))
    again = locate_photo(warehouse, ENV, photo)
    assert again.embeddings == "stored"
    assert (again.in_map, again.instance_id) == (True, 1)
    assert again.threshold == cal.threshold
    assert load_calibration(path) == cal  # reused, seed 1 kept

    before = calibration_fingerprint(LocateContext(warehouse, ENV, PRETRAINED, "none"), cal.seed)
    extra = tmp_path / "more"
    write_image(extra / "query" / "circle" / "new.png", draw("circle", np.random.default_rng(5)))
    added = photos_table(scan_photo_folder(extra), ENV, "", 1).table
    merge_photos(warehouse, ENV, added)
    after_ctx = LocateContext(warehouse, ENV, PRETRAINED, "none")
    new_photo = load_photo(extra / "query" / "circle" / "new.png").rgb
    write_embeddings(warehouse, ["photo"], added["photo_id"].to_pylist(),
                     after_ctx.embed_photos([new_photo]))
    assert calibration_fingerprint(after_ctx, cal.seed) != before
    assert locate_photo(warehouse, ENV, photo).embeddings == "stored"
    redone = load_calibration(path)
    assert redone is not None and redone.seed == cal.seed
    assert redone.fingerprint == calibration_fingerprint(after_ctx, cal.seed)
    assert redone.n_calibration + redone.n_in_map == 9


def test_model_choice_prefers_crossia_then_dann_then_simview(warehouse: Path) -> None:
    def register(method: str, map_version: str) -> str:
        version = f"{method}-{map_version}"
        register_model(warehouse, ModelRecord(
            env_id=ENV, model_version=version, method=method, shots=None,
            backbone="efficientnet_lite0", hyperparams={}, seed=0,
            input_fingerprints={"map_version": map_version}, curve=[], wall_s=0.0), {})
        return version

    assert resolve_model_version(warehouse, ENV, MAP_VERSION, None) == PRETRAINED
    register("crossia", "map-other")  # trained on another map: not a candidate
    simview = register("simview", MAP_VERSION)
    assert resolve_model_version(warehouse, ENV, MAP_VERSION, None) == simview
    dann = register("crossia_dann", MAP_VERSION)
    assert resolve_model_version(warehouse, ENV, MAP_VERSION, None) == dann
    crossia = register("crossia", MAP_VERSION)
    assert resolve_model_version(warehouse, ENV, MAP_VERSION, None) == crossia
    assert resolve_model_version(warehouse, ENV, MAP_VERSION, simview) == simview


def test_framing_is_judged_once_by_the_pretrained_encoder_for_every_model(
    built: Built, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The embed stage's framing: a photo that is a crop's own image is a close-up, embedded
    whole by any model (here a random ResNet-18 registered as trained); a photo with room
    around its object keeps its centre squares; a second model's embed reuses the framing.
    The pretrained model's embed, which computes the framing, embeds the crops once."""
    warehouse = tmp_path / "warehouse"
    shutil.copytree(built.plain, warehouse)
    extra = tmp_path / "extra"
    (extra / "query" / "square").mkdir(parents=True)
    (extra / "query" / "square" / "close.jpg").write_bytes(built.crop_jpegs["c2-0"])
    rng = np.random.default_rng(3)
    coarse = rng.integers(0, 255, (12, 16, 3), dtype=np.uint8)
    room = cv2.resize(coarse, (640, 480), interpolation=cv2.INTER_CUBIC)
    room[160:320, 240:400] = draw("circle", rng)
    write_image(extra / "query" / "circle" / "room.png", room)
    added = photos_table(scan_photo_folder(extra), ENV, "", time.time_ns()).table
    merge_photos(warehouse, ENV, added)
    ids = dict(zip(added["object_name"].to_pylist(), added["photo_id"].to_pylist(), strict=True))

    torch.manual_seed(0)
    other = build_encoder("resnet18")
    version = "crossia-random"
    register_model(warehouse, ModelRecord(
        env_id=ENV, model_version=version, method="crossia", shots=5,
        backbone="resnet18", hyperparams={"input_size": 128}, seed=0,
        input_fingerprints={"map_version": MAP_VERSION}, curve=[], wall_s=0.0),
        other.state_dict())
    crop_passes: list[int] = []

    def counted(module: Any) -> None:
        real = module.embed_images

        def embed(encoder: Any, images: list[np.ndarray], **kw: Any) -> np.ndarray:
            if len(images) == len(built.crop_jpegs):
                crop_passes.append(len(images))
            return np.asarray(real(encoder, images, **kw))

        monkeypatch.setattr(module, "embed_images", embed)

    counted(framing_stage)
    counted(encoders_task)
    embed_task.fn(warehouse, ENV, PRETRAINED, "none", False, False)
    assert len(crop_passes) == 1
    embed_task.fn(warehouse, ENV, version, "none", False, False)
    assert len(crop_passes) == 2  # the trained model's own; the framing is stored

    values = {"env_id": ENV, "map_version": MAP_VERSION}
    framing = read_partition(warehouse, "photo_framing", values)
    judged = dict(zip(framing["photo_id"].to_pylist(), framing["close_up"].to_pylist(),
                      strict=True))
    assert (judged[ids["square"]], judged[ids["circle"]]) == (True, False)
    runs = read_table(warehouse, "stage_runs", filters=[("stage", "=", "framing")])
    assert sorted(runs["status"].to_pylist()) == ["cached", "done"]

    vecs = {m: read_embeddings(warehouse, ENV, m, MAP_VERSION) for m in (PRETRAINED, version)}
    data = load_env_data(warehouse, ENV, "none")
    reference = embed_images(reference_encoder(), data.crop_images(), size=PRETRAINED_SIZE)
    stored_crops = np.stack([vecs[PRETRAINED][c] for c in data.crops["crop_id"].to_pylist()])
    np.testing.assert_allclose(stored_crops, reference, atol=1e-5)
    for model, stored in vecs.items():  # the photo is the crop's image, stored re-encoded
        assert float(stored[ids["square"]] @ stored["c2-0"]) > 0.99, model
    ctx = LocateContext(warehouse, ENV, version, "none")
    square = decode_rgb(ctx.data.photo_jpegs([ids["square"]])[0])
    np.testing.assert_allclose(vecs[version][ids["square"]],
                               embed_images(other, [square], size=ctx.size)[0], atol=1e-4)
    # the room photo gets the trained model's centre squares, in the stage and in locate alike
    stored_room = decode_rgb(ctx.data.photo_jpegs([ids["circle"]])[0])
    centre = embed_photos(other, [stored_room], size=ctx.size)[0]
    np.testing.assert_allclose(vecs[version][ids["circle"]], centre, atol=1e-4)
    np.testing.assert_allclose(ctx.embed_photos([stored_room])[0], centre, atol=1e-4)
    whole = embed_images(other, [stored_room], size=ctx.size)[0]
    assert np.abs(whole - centre).max() > 1e-2  # the two views differ well beyond the tolerance
