"""The map's ceilings on a world: its fusion fed with the world's own poses and object masks."""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pytest

from tasks.benchmark.ceilings import (
    fused_instance_voxels,
    map_ceilings,
    true_poses,
    true_segments,
)
from tasks.benchmark.ground_truth import (
    WorldTruth,
    depth_by_gt_frame,
    match_map,
    observed_samples,
)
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
    world: tuple[WorldTruth, pa.Table],
) -> None:
    """Association across frames keeps one id per object (every instance is a distinct object);
    strict voxel equality still scores the map well under matching within a voxel, as depth
    noise spreads each surface over the voxels beside it."""
    truth, frames = world
    poses = true_poses(truth, frames)
    config = MapConfig(min_observations=1)
    voxels = fused_instance_voxels(frames, poses, true_segments(truth, frames), config)
    seen = observed_samples(truth, *depth_by_gt_frame(truth, frames), config.voxel_size)
    strict = match_map(truth, voxels, poses, seen)
    near = match_map(truth, voxels, poses, seen, tolerance_voxels=1)
    assert strict["n_instances"] >= 5
    assert strict["precision"] == 1.0
    assert len(set(strict["object_of_instance"].values())) == strict["n_instances"]
    assert near["mean_iou"] > strict["mean_iou"] + 0.2


def test_the_ceilings_score_the_segments_given_on_true_poses(
    world: tuple[WorldTruth, pa.Table],
) -> None:
    truth, frames = world
    seen = observed_samples(truth, *depth_by_gt_frame(truth, frames), MapConfig().voxel_size)
    masks = true_segments(truth, frames)
    same = map_ceilings(truth, frames, masks, seen, MapConfig())
    assert same["true_poses"] == same["true_poses_and_masks"]
    empty = pa.table(
        {"frame_idx": masks["frame_idx"], "labels_png": [b""] * masks.num_rows}
    ).filter(pa.array([False] * masks.num_rows))
    none = map_ceilings(truth, frames, empty, seen, MapConfig())
    assert none["true_poses"]["n_map_instances"] == 0
    assert none["true_poses_and_masks"]["n_map_instances"] > 0
