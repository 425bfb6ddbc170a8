"""Locating on arrays: instance scores, the "not in the map" threshold, the query split, the
navigation goal and the calibration file."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from tasks.locate import (
    Calibration,
    best_excluding,
    choose_threshold,
    decision_rates,
    instance_scores,
    load_calibration,
    navigation_goal,
    save_calibration,
)
from tasks.locate.calibration import CalibrationError, calibration_half, split_scores
from tasks.locate.scoring import ranked
from tasks.mapping.occupancy import FloorGrid

CROP_INSTANCE = np.array([7, 3, 7, 12, 3], dtype=np.int32)  # sparse ids, unsorted


def test_instance_score_is_the_best_crop() -> None:
    sim = np.array([[0.1, 0.5, 0.9, 0.2, 0.4], [0.3, 0.2, 0.1, 0.8, 0.6]], np.float32)
    s = instance_scores(sim, CROP_INSTANCE)
    assert s.instance_ids.tolist() == [3, 7, 12]
    np.testing.assert_allclose(s.scores, [[0.5, 0.9, 0.2], [0.6, 0.3, 0.8]])
    assert (s.column_of(12), s.column_of(5)) == (2, None)
    np.testing.assert_allclose(best_excluding(s, np.array([7, 99], np.int32)), [0.5, 0.8])
    best = ranked(s.instance_ids, s.scores[0], 2)
    assert [i for i, _ in best] == [7, 3]
    assert [v for _, v in best] == pytest.approx([0.9, 0.5])
    tie = np.array([0.5, 0.5, 0.1], np.float32)
    assert [i for i, _ in ranked(s.instance_ids, tie, 3)] == [3, 7, 12]
    with pytest.raises(ValueError, match="does not fit"):
        instance_scores(sim[:, :3], CROP_INSTANCE)


def test_threshold_separates_present_from_absent() -> None:
    rng = np.random.default_rng(0)
    present = rng.normal(0.8, 0.03, 200).astype(np.float32)
    absent = rng.normal(0.5, 0.03, 200).astype(np.float32)
    t = choose_threshold(present, absent)
    assert absent.max() < t <= present.min()
    assert t == pytest.approx((absent.max() + present.min()) / 2, abs=1e-6)
    rates = decision_rates(present, absent, t)
    assert (rates.precision, rates.recall, rates.absent_precision, rates.absent_recall) == (
        1.0, 1.0, 1.0, 1.0)


def test_threshold_maximises_youden_j_when_scores_overlap() -> None:
    rng = np.random.default_rng(1)
    present = rng.normal(0.7, 0.1, 300).astype(np.float32)
    absent = rng.normal(0.55, 0.1, 150).astype(np.float32)

    def j(t: float) -> float:
        return float(np.mean(present >= t) - np.mean(absent >= t))

    t = choose_threshold(present, absent)
    grid = np.unique(np.concatenate([present, absent]))
    assert j(t) == pytest.approx(max(j(float(g)) for g in grid))
    rates = decision_rates(present, absent, t)
    tp, fp = int(np.sum(present >= t)), int(np.sum(absent >= t))
    assert rates.precision == pytest.approx(tp / (tp + fp))
    assert rates.recall == pytest.approx(tp / 300)
    assert rates.absent_recall == pytest.approx(1 - fp / 150)
    assert (rates.n_in_map, rates.n_not_in_map) == (300, 150)


def test_rates_without_answers_are_none() -> None:
    present = np.array([0.9], np.float32)
    absent = np.array([0.2], np.float32)
    rates = decision_rates(present, absent, 2.0)  # nothing passes
    assert rates.precision is None and rates.recall == 0.0 and rates.absent_recall == 1.0
    with pytest.raises(ValueError):
        choose_threshold(present, absent[:0])


def test_calibration_half_is_per_object_deterministic_and_seeded() -> None:
    ids = [f"p{i}" for i in range(9)]
    names = ["a"] * 4 + ["b"] * 3 + ["c"] * 1 + ["d"]
    half = calibration_half(ids, names, seed=0)
    per_object = {n: int(half[[i for i, m in enumerate(names) if m == n]].sum())
                  for n in "abcd"}
    assert per_object == {"a": 2, "b": 2, "c": 1, "d": 1}
    order = [8, 3, 5, 0, 7, 1, 6, 2, 4]  # the same photos listed in another order
    shuffled = calibration_half([ids[i] for i in order], [names[i] for i in order], seed=0)
    assert shuffled.tolist() == half[order].tolist()
    seeds = {tuple(calibration_half(ids, names, seed=s).tolist()) for s in range(8)}
    assert len(seeds) > 1


def test_split_scores_uses_the_calibration_rows_only() -> None:
    crop_instance = np.array([1, 1, 2, 3], np.int32)
    truth = np.array([1, 2, 3, 1], np.int32)
    # query rows: high score on the true instance's crop, lower elsewhere
    sim = np.array([[0.9, 0.4, 0.3, 0.2],
                    [0.3, 0.2, 0.8, 0.5],
                    [0.1, 0.6, 0.2, 0.95],
                    [0.2, 0.7, 0.65, 0.1]], np.float32)
    calibrate = np.array([True, True, True, False])
    split = split_scores(sim, crop_instance, truth, calibrate)
    # calibration: present 0.9 / 0.8 / 0.95, absent 0.3 / 0.5 / 0.6 -> half way 0.6 .. 0.8
    assert split.threshold == pytest.approx(0.7)
    np.testing.assert_allclose(split.test_present, [0.7])
    np.testing.assert_allclose(split.test_absent, [0.65])
    assert split.test_top1.tolist() == [True] and split.n_calibration == 3
    with pytest.raises(CalibrationError):
        split_scores(sim, crop_instance, truth, np.zeros(4, bool))
    with pytest.raises(CalibrationError, match="two instances"):
        split_scores(sim[:, :2], crop_instance[:2], truth, calibrate)


def _grid() -> FloorGrid:
    """4 m x 4 m of 0.1 m cells from (0, 0); a 1 m x 1 m object footprint around (2, 2); a
    walled-off 0.4 m pocket in the corner at (3.6.., 3.6..)."""
    free = np.ones((40, 40), dtype=bool)
    free[15:25, 15:25] = False
    free[34, 34:] = False
    free[34:, 34] = False
    return FloorGrid((0, 0), 0.1, 0.02, free)


def test_goal_is_free_near_the_centroid_and_faces_it() -> None:
    grid = _grid()
    centroid = (2.0, 2.0, 0.7)
    goal = navigation_goal(grid, centroid)
    assert goal is not None
    assert 0.5 <= math.hypot(goal.x - 2.0, goal.y - 2.0) <= 1.0
    assert grid.free[int(goal.x / 0.1), int(goal.y / 0.1)]
    assert goal.z == 0.02
    assert (math.cos(goal.yaw), math.sin(goal.yaw)) == pytest.approx(
        ((2.0 - goal.x) / math.hypot(2.0 - goal.x, 2.0 - goal.y),
         (2.0 - goal.y) / math.hypot(2.0 - goal.x, 2.0 - goal.y)))


def test_no_goal_when_nothing_free_and_reachable_is_near() -> None:
    grid = _grid()
    assert navigation_goal(grid, (2.0, 2.0, 0.7), max_dist=0.4) is None  # inside the footprint
    assert navigation_goal(grid, (6.0, 6.0, 0.5)) is None  # beyond the floor
    # the pocket is free but not in the largest region, unless the robot stands in it
    pocket = navigation_goal(grid, (3.8, 3.8, 0.5), max_dist=0.2)
    assert pocket is None
    inside = navigation_goal(grid, (3.8, 3.8, 0.5), max_dist=0.2, start_xy=(3.75, 3.75))
    assert inside is not None and inside.x > 3.5 and inside.y > 3.5
    assert navigation_goal(grid, (2.0, 2.0, 0.7), start_xy=(3.75, 3.75)) is None


def test_calibration_file_round_trips(tmp_path: Path) -> None:
    cal = Calibration(
        threshold=0.61, precision=0.9, recall=None, absent_precision=1.0, absent_recall=0.5,
        n_in_map=10, n_not_in_map=10, top1_accuracy=0.8, n_calibration=12, rule="r", seed=3,
        model_version="crossia-abc", map_version="map-1", deblur="none", fingerprint="f" * 64,
        created_ns=123,
    )
    path = tmp_path / "models" / "home" / "locate-crossia-abc.json"
    save_calibration(path, cal)
    assert load_calibration(path) == cal
    assert [p.name for p in path.parent.iterdir()] == [path.name]  # no temporary left behind
    path.write_text("{not json")
    assert load_calibration(path) is None
    assert load_calibration(tmp_path / "missing.json") is None
