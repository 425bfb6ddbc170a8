"""Which registered models an evaluation should use."""

from __future__ import annotations

import json

import pyarrow.compute as pc

from tasks.warehouse.location import WarehouseRoot
from tasks.warehouse.store import read_table

TRAINED_METHODS = ("simview", "crossia", "crossia_dann")


def newest_models(
    root: WarehouseRoot, env_id: str, map_version: str
) -> dict[str, dict[str, object]]:
    """method -> its newest model trained on this map's crops (methods without one are absent)."""
    models = read_table(root, "models")
    models = models.filter(pc.equal(models["env_id"], env_id))
    best: dict[str, dict[str, object]] = {}
    for row in models.to_pylist():
        if row["method"] not in TRAINED_METHODS:
            continue
        if json.loads(row["input_fingerprints_json"]).get("map_version") != map_version:
            continue
        cur = best.get(row["method"])
        if cur is None or int(row["created_ns"]) > int(str(cur["created_ns"])):
            best[row["method"]] = row
    return best
