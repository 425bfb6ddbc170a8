"""The map's ceilings on a world (its fusion fed with the world's own poses and object masks), and
the grading of a map's labels on its own geometry."""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pytest
from numpy.typing import NDArray

from tasks.benchmark.ceilings import (
    fused_instance_voxels,
    map_ceilings,
    shifted_truth_iou,
    true_poses,
    true_segments,
)
from tasks.benchmark.ground_truth import (
    WorldTruth,
    depth_by_gt_frame,
    match_map,
    observed_samples,
)
from tasks.benchmark.map_geometry import score_on_map_geometry
from tasks.ingest import IngestOptions, LogMeta, ingest_log
from tasks.mapping.config import MapConfig
from tasks.transforms import pose7_to_matrix
from tasks.world.generate import generate_world


@pytest.fixture(scope="module")
def world(tmp_path_factory: pytest.TempPathFactory) -> tuple[WorldTruth, pa.Table]:
    out = tmp_path_factory.mktemp("world") / "w"
    summary = generate_world(out, seed=3, small=True, progress=False)
    frames = ingest_log(summary.logs["ros1"], LogMeta("r", "e", "l"), IngestOptions(), "fp").frames
    return WorldTruth(out), frames


@pytest.fixture(scope="module")
def seen(world: tuple[WorldTruth, pa.Table]) -> dict[int, NDArray[np.bool_]]:
    truth, frames = world
    return observed_samples(truth, *depth_by_gt_frame(truth, frames), MapConfig().voxel_size)


def test_true_poses_and_masks_are_the_worlds(world: tuple[WorldTruth, pa.Table]) -> None:
    truth, frames = world
    poses = true_poses(truth, frames)
    assert poses["frame_idx"].to_pylist() == frames["frame_idx"].to_pylist()
    for row in poses.to_pylist()[::7]:
        expected = truth.camera_poses[truth.frame_of_stamp[row["stamp_ns"]]]
        pose = pose7_to_matrix([row[k] for k in ("x", "y", "z", "qx", "qy", "qz", "qw")])
        np.testing.assert_allclose(pose, expected, atol=1e-5)  # the CSV keeps 6 digits
    assert true_segments(truth, frames).num_rows == frames.num_rows


def test_fed_the_worlds_masks_and_poses_the_map_makes_one_instance_per_object(
    world: tuple[WorldTruth, pa.Table], seen: dict[int, NDArray[np.bool_]]
) -> None:
    """Association across frames keeps one id per object (every instance is a distinct object);
    strict voxel equality still scores the map well under matching within a voxel, as depth
    noise spreads each surface over the voxels beside it."""
    truth, frames = world
    poses = true_poses(truth, frames)
    config = MapConfig(min_observations=1)
    voxels = fused_instance_voxels(frames, poses, true_segments(truth, frames), config)
    strict = match_map(truth, voxels, poses, seen)
    near = match_map(truth, voxels, poses, seen, tolerance_voxels=1)
    assert strict["n_instances"] >= 5
    assert strict["precision"] == 1.0
    assert len(set(strict["object_of_instance"].values())) == strict["n_instances"]
    assert near["mean_iou"] > strict["mean_iou"] + 0.2


def _jittered(poses: pa.Table, sigma_m: float) -> pa.Table:
    """The poses with a random position error of each frame's own (seeded)."""
    rng = np.random.default_rng(0)
    for axis in ("x", "y", "z"):
        values = poses[axis].to_numpy() + rng.normal(0.0, sigma_m, poses.num_rows)
        poses = poses.set_column(
            poses.schema.get_field_index(axis), axis, pa.array(values, pa.float64())
        )
    return poses


def _masks_map(frames: pa.Table, poses: pa.Table, masks: pa.Table) -> pa.Table:
    return fused_instance_voxels(frames, poses, masks, MapConfig())


def test_the_ceilings_score_the_segments_and_poses_given(
    world: tuple[WorldTruth, pa.Table], seen: dict[int, NDArray[np.bool_]]
) -> None:
    truth, frames = world
    exact = true_poses(truth, frames)
    masks = true_segments(truth, frames)
    same = map_ceilings(
        truth, frames, exact, masks, seen, MapConfig(), masks, _masks_map(frames, exact, masks)
    )
    assert same["true_poses"] == same["true_masks"] == same["true_poses_and_masks"]

    moved = _jittered(exact, 0.01)
    jittered = map_ceilings(
        truth, frames, moved, masks, seen, MapConfig(), masks, _masks_map(frames, moved, masks)
    )
    assert jittered["true_poses"] == same["true_poses"]
    assert jittered["true_poses_and_masks"] == same["true_poses_and_masks"]
    fused, exact_iou = jittered["true_masks"]["strict"], same["true_masks"]["strict"]
    assert fused["mean_iou"] < exact_iou["mean_iou"] - 0.05

    empty = masks.filter(pa.array([False] * masks.num_rows))
    none = map_ceilings(
        truth, frames, exact, empty, seen, MapConfig(), masks, _masks_map(frames, exact, masks)
    )
    assert none["true_poses"]["n_map_instances"] == 0
    assert none["true_masks"]["n_map_instances"] > 0


def test_strict_voxel_iou_falls_with_a_rigid_shift_of_the_truth(
    world: tuple[WorldTruth, pa.Table],
) -> None:
    truth, _ = world
    iou = shifted_truth_iou(truth, MapConfig().voxel_size, shifts_mm=(0, 2, 10, 40))
    assert iou["0mm"] == 1.0
    assert 1.0 > iou["2mm"] > iou["10mm"] > iou["40mm"]
    assert iou["40mm"] < 0.3  # two voxels away: only surfaces running along the shift overlap


def _with_ids(voxels: pa.Table, ids: NDArray[np.int64]) -> pa.Table:
    column = voxels.schema.get_field_index("instance_id")
    return voxels.set_column(column, "instance_id", pa.array(ids, voxels.schema.field(column).type))


def test_on_its_own_geometry_a_map_is_graded_by_its_labels_alone(
    world: tuple[WorldTruth, pa.Table], seen: dict[int, NDArray[np.bool_]]
) -> None:
    """The masks fused on poses 1 cm off score their own reference whole, though strict voxel
    equality with the world's surface marks them down; merging instances or losing voxels
    costs recall or IoU."""
    truth, frames = world
    poses = _jittered(true_poses(truth, frames), 0.01)
    reference = _masks_map(frames, poses, true_segments(truth, frames))
    itself = score_on_map_geometry(truth, reference, reference, poses, seen)
    assert itself["strict"]["recall"] == 1.0
    assert itself["strict"]["mean_iou"] == 1.0
    assert itself["n_reference_objects"] >= 4
    assert match_map(truth, reference, poses, seen)["mean_iou"] < 0.9

    instances = reference.filter(pc.equal(reference["layer"], "instance"))
    ids = instances["instance_id"].to_numpy().astype(np.int64)
    merged = _with_ids(instances, np.full_like(ids, ids.min()))
    assert score_on_map_geometry(truth, merged, reference, poses, seen)["strict"]["recall"] < 0.5

    halved = instances.take(np.arange(0, instances.num_rows, 2))
    half = score_on_map_geometry(truth, halved, reference, poses, seen)["strict"]
    assert half["recall"] == 1.0
    assert 0.35 < half["mean_iou"] < 0.65
