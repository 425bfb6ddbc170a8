"""What locating needs from a map version: instance centroids and the free floor grid."""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any

import pyarrow as pa
import pyarrow.compute as pc

from tasks.mapping.config import MapConfig
from tasks.mapping.occupancy import FloorGrid
from tasks.mapping.persist import load_map
from tasks.warehouse.location import WarehouseRoot
from tasks.warehouse.store import read_partition, read_table

Point = tuple[float, float, float]


@dataclass(frozen=True)
class MapView:
    centroids: dict[int, Point]  # instance id -> centroid, from the instances table
    grid: FloorGrid | None  # None when the map has no occupancy layer (imported crops)


def _map_params(warehouse: WarehouseRoot, env_id: str, map_version: str) -> dict[str, Any]:
    """MapConfig options the map stage ran with (floor height, robot height, ...)."""
    runs = read_table(warehouse, "stage_runs", filters=[("env_id", "=", env_id),
                                                        ("stage", "=", "map")])
    for row in runs.select(["status", "params_json", "partition_json"]).to_pylist():
        if row["status"] != "failed" and \
                json.loads(row["partition_json"]).get("map_version") == map_version:
            params: dict[str, Any] = json.loads(row["params_json"])
            params.pop("deblur", None)
            return params
    return {}


def _layer_voxel_size(voxels: pa.Table, layer: str) -> float | None:
    sizes = voxels.filter(pc.equal(voxels["layer"], layer))["voxel_size"].unique().to_pylist()
    return float(sizes[0]) if sizes else None


def _floor_grid(warehouse: WarehouseRoot, env_id: str, map_version: str, voxels: pa.Table,
                instances: pa.Table) -> FloorGrid | None:
    occupancy = _layer_voxel_size(voxels, "occupied")
    if occupancy is None:
        return None
    params = _map_params(warehouse, env_id, map_version)
    params["occupancy_voxel"] = occupancy
    params["voxel_size"] = _layer_voxel_size(voxels, "instance") or params.get(
        "voxel_size", MapConfig().voxel_size)
    return load_map(voxels, instances, MapConfig(**params)).floor_grid()


def load_map_view(warehouse: WarehouseRoot, env_id: str, map_version: str) -> MapView:
    values = {"env_id": env_id, "map_version": map_version}
    instances = read_partition(warehouse, "instances", values)
    centroids = {
        int(r["instance_id"]): (float(r["cx"]), float(r["cy"]), float(r["cz"]))
        for r in instances.select(["instance_id", "cx", "cy", "cz"]).to_pylist()
    }
    voxels = read_partition(warehouse, "voxels", values)
    return MapView(centroids, _floor_grid(warehouse, env_id, map_version, voxels, instances))
