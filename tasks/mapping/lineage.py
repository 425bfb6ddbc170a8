"""Which map version a rebuild is matched against, and the highest instance id used so far.

Both are map-stage parameters, so they are part of the map's fingerprint and version: a map
version names its whole ancestry and its ids follow from its inputs alone. A build that already
ran (same inputs, parameters and code) takes the lineage it ran with, so running it again finds
its outputs and recomputes nothing; any other build descends from the environment's newest map.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import pyarrow.compute as pc

from tasks.warehouse.location import WarehouseRoot
from tasks.warehouse.store import read_table


@dataclass(frozen=True)
class Lineage:
    previous_map_version: str | None
    max_used_instance_id: int

    def params(self) -> dict[str, Any]:
        return {
            "previous_map_version": self.previous_map_version,
            "max_used_instance_id": self.max_used_instance_id,
        }

    @classmethod
    def from_params(cls, params: dict[str, Any]) -> Lineage:
        return cls(params.get("previous_map_version"), int(params.get("max_used_instance_id", 0)))


def map_lineage(
    root: WarehouseRoot, env_id: str, deblur: str, fingerprint_of: Callable[[Lineage], str]
) -> Lineage:
    """The lineage of this build; ``fingerprint_of`` gives its map-stage fingerprint under one."""
    runs = read_table(root, "stage_runs", filters=[("env_id", "=", env_id), ("stage", "=", "map")])
    rows = sorted(
        (
            r
            for r in runs.select(
                ["status", "params_json", "partition_json", "finished_ns", "fingerprint"]
            ).to_pylist()
            if r["status"] != "failed"
            and json.loads(r["params_json"]).get("deblur", "none") == deblur
        ),
        key=lambda r: -int(r["finished_ns"]),
    )
    for r in rows:
        lineage = Lineage.from_params(json.loads(r["params_json"]))
        if fingerprint_of(lineage) == r["fingerprint"]:
            return lineage
    if not rows:
        return Lineage(None, _max_instance_id(root, env_id))
    latest = json.loads(rows[0]["partition_json"]).get("map_version")
    return Lineage(latest, _max_instance_id(root, env_id))


def _max_instance_id(root: WarehouseRoot, env_id: str) -> int:
    ids = read_table(root, "instances", filters=[("env_id", "=", env_id)], columns=["instance_id"])
    top = pc.max(ids["instance_id"]).as_py() if ids.num_rows else None
    return int(top) if top is not None else 0
