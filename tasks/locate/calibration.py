"""Calibrating the "not in the map" threshold on held-out query photos.

Query photos of linked objects are split per object, by photo, into a calibration and a test
half (a seeded hash order, so adding a photo moves no other photo). Every query gives two
scores: its best instance score (the object is in the map: present) and its best score once its
object's instance is removed from the candidates (leave-one-object-out: absent). The threshold is
chosen on the calibration half (threshold.py) and its decisions measured on the test half.
The result is kept as JSON beside the model's weights and recomputed when the model, the map,
the crops, the photos or the links change.
"""

from __future__ import annotations

import hashlib
import json
import logging
import time
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tasks.locate.context import LocateContext
from tasks.locate.scoring import best_excluding, instance_scores
from tasks.locate.threshold import RULE, choose_threshold, decision_rates
from tasks.warehouse.fingerprint import fingerprint_json
from tasks.warehouse.location import (
    WarehouseFile,
    WarehouseRoot,
    read_bytes,
    warehouse_file,
    write_bytes_atomic,
)
from tasks.warehouse.store import safe_key

I32 = NDArray[np.int32]
BoolArray = NDArray[np.bool_]
CALIBRATION_SEED = 0

log = logging.getLogger(__name__)


class CalibrationError(ValueError):
    """Too few query photos or instances to calibrate the threshold."""


@dataclass(frozen=True)
class Calibration:
    threshold: float
    precision: float | None  # test half, "in the map" answers
    recall: float | None
    absent_precision: float | None  # test half, "not in the map" answers
    absent_recall: float | None
    n_in_map: int  # test-half queries of objects in the map
    n_not_in_map: int  # test-half queries with their object's instance removed
    top1_accuracy: float | None  # test-half queries whose best instance is the true one
    n_calibration: int  # calibration-half queries
    rule: str
    seed: int
    model_version: str
    map_version: str
    deblur: str
    fingerprint: str
    created_ns: int

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Calibration:
        return cls(**d)


def calibration_path(warehouse: WarehouseRoot, env_id: str, model_version: str) -> WarehouseFile:
    return warehouse_file(
        warehouse, f"models/{safe_key(env_id)}/locate-{safe_key(model_version)}.json"
    )


def save_calibration(path: WarehouseFile, calibration: Calibration) -> None:
    text = json.dumps(calibration.to_dict(), indent=2, sort_keys=True)
    write_bytes_atomic(path, text.encode())


def load_calibration(path: WarehouseFile) -> Calibration | None:
    """The stored calibration, or None when it is missing or unreadable."""
    try:
        return Calibration.from_dict(json.loads(read_bytes(path)))
    except FileNotFoundError:
        return None
    except (ValueError, TypeError) as exc:
        log.warning("ignoring unreadable calibration %s (%s)", path, exc)
        return None


def calibration_half(photo_ids: list[str], object_names: list[str], seed: int) -> BoolArray:
    """True for the calibration half: per object, the first ceil(n/2) photos in seeded hash
    order (an object with one photo calibrates only)."""
    mask = np.zeros(len(photo_ids), dtype=bool)
    by_object: dict[str, list[int]] = {}
    for i, name in enumerate(object_names):
        by_object.setdefault(name, []).append(i)
    for rows in by_object.values():
        order = sorted(rows, key=lambda i: hashlib.sha256(
            f"{seed}:{photo_ids[i]}".encode()).hexdigest())
        mask[order[: (len(order) + 1) // 2]] = True
    return mask


@dataclass(frozen=True)
class ScoreSplit:
    """Present and absent best scores of calibration and test queries."""

    threshold: float
    test_present: NDArray[np.float32]
    test_absent: NDArray[np.float32]
    test_top1: NDArray[np.bool_]
    n_calibration: int


def split_scores(sim: NDArray[np.float32], crop_instance: I32, true_instance: I32,
                 calibrate: BoolArray) -> ScoreSplit:
    """Threshold from the calibration rows of sim (queries x crops); the test rows' scores."""
    if not calibrate.any():
        raise CalibrationError("no query photos to calibrate on")
    scores = instance_scores(sim, crop_instance)
    if len(scores.instance_ids) < 2:
        raise CalibrationError("calibrating needs at least two instances with crops")
    present = scores.scores.max(axis=1)
    absent = best_excluding(scores, true_instance)
    top1 = scores.instance_ids[np.argmax(scores.scores, axis=1)] == true_instance
    threshold = choose_threshold(present[calibrate], absent[calibrate])
    test = ~calibrate
    return ScoreSplit(threshold, present[test], absent[test], top1[test],
                      int(calibrate.sum()))


def calibration_fingerprint(ctx: LocateContext, seed: int) -> str:
    return fingerprint_json({
        "rule": RULE, "seed": seed, "model_version": ctx.model_version,
        "weights": ctx.weights_fp, "map_version": ctx.data.map_version,
        "deblur": ctx.data.deblur, **ctx.data.fingerprints(),
    })


def _calibrate(ctx: LocateContext, seed: int) -> Calibration:
    queries = ctx.data.photo_split("query")
    if queries.num_rows == 0:
        raise CalibrationError(
            f"environment {ctx.env_id!r} has no query photos of linked objects to calibrate "
            "the 'not in the map' threshold; add some with `bridgenav photos add`")
    truth = np.array([ctx.data.links[n] for n in queries["object_name"].to_pylist()],
                     dtype=np.int32)
    scorable = np.isin(truth, ctx.crop_instances)  # an instance without crops is never ranked
    queries, truth = queries.filter(scorable), truth[scorable]
    ids = queries["photo_id"].to_pylist()
    names = queries["object_name"].to_pylist()
    sim = ctx.vectors(ids, lambda: ctx.data.photo_jpegs(ids), photos=True) @ ctx.crop_vectors.T
    split = split_scores(sim, ctx.crop_instances, truth, calibration_half(ids, names, seed))
    rates = decision_rates(split.test_present, split.test_absent, split.threshold)
    return Calibration(
        threshold=split.threshold, precision=rates.precision, recall=rates.recall,
        absent_precision=rates.absent_precision, absent_recall=rates.absent_recall,
        n_in_map=rates.n_in_map, n_not_in_map=rates.n_not_in_map,
        top1_accuracy=float(split.test_top1.mean()) if len(split.test_top1) else None,
        n_calibration=split.n_calibration, rule=RULE, seed=seed,
        model_version=ctx.model_version, map_version=ctx.data.map_version,
        deblur=ctx.data.deblur, fingerprint=calibration_fingerprint(ctx, seed),
        created_ns=time.time_ns(),
    )


def calibration_for(ctx: LocateContext) -> Calibration:
    """The stored calibration when it was made from the same inputs, else a fresh one (with the
    stored one's seed, if any), stored."""
    path = calibration_path(ctx.warehouse, ctx.env_id, ctx.model_version)
    stored = load_calibration(path)
    seed = stored.seed if stored is not None else CALIBRATION_SEED
    if stored is not None and stored.fingerprint == calibration_fingerprint(ctx, seed):
        return stored
    calibration = _calibrate(ctx, seed)
    save_calibration(path, calibration)
    return calibration


def calibrate_threshold(warehouse: WarehouseRoot, env_id: str, model_version: str | None = None,
                        deblur: str = "none", seed: int = CALIBRATION_SEED) -> Calibration:
    """Calibrate (always recomputing) and store the threshold of one model on the current map."""
    ctx = LocateContext(warehouse, env_id, model_version, deblur)
    calibration = _calibrate(ctx, seed)
    save_calibration(calibration_path(warehouse, env_id, ctx.model_version), calibration)
    return calibration
