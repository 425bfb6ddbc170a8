"""What the report reads from the warehouse: only the columns each section draws.

Queries run in an in-memory DuckDB over fresh views of the Parquet files (the catalog's view
definitions), so the report never writes to the warehouse, never holds its catalog lock, and
sees tables that appeared after the catalog was last refreshed.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import duckdb
import numpy as np
import pyarrow as pa
from numpy.typing import NDArray

from schemas.tables import TABLES
from tasks.benchmark.ground_truth import WorldTruth, map_from_world
from tasks.datasets import DataError, current_map_version
from tasks.evaluate.tables import METHODS, REPORT_NAMES
from tasks.warehouse.catalog import attach_filesystem, create_view
from tasks.warehouse.location import WarehouseRoot

F32 = NDArray[np.float32]
F64 = NDArray[np.float64]
I32 = NDArray[np.int32]

#: Order of methods in tables and small multiples: the baseline first, then as in the paper.
METHOD_ORDER = ("sift", *(m for m in METHODS if m != "sift"))


def method_rank(method: str) -> int:
    return METHOD_ORDER.index(method) if method in METHOD_ORDER else len(METHOD_ORDER)


def method_label(method: str) -> str:
    return REPORT_NAMES.get(method, method)


class Warehouse:
    """Read-only SQL over a warehouse's tables."""

    def __init__(self, root: WarehouseRoot) -> None:
        self.root = root
        self._con = duckdb.connect()
        attach_filesystem(self._con, root)
        for spec in TABLES.values():
            create_view(self._con, root, spec)

    def close(self) -> None:
        self._con.close()

    def __enter__(self) -> Warehouse:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def query(self, sql: str, params: Sequence[Any] = ()) -> pa.Table:
        return self._con.sql(sql, params=list(params)).to_arrow_table()


def in_list(values: Sequence[object]) -> str:
    """Placeholders for ``col IN (...)`` (DuckDB pushes constant IN lists into the scan)."""
    return "(" + ", ".join("?" for _ in values) + ")" if values else "(NULL)"


@dataclass(frozen=True)
class MetricRow:
    run_id: str
    method: str
    model_version: str | None
    shots: int | None
    deblur: str
    sr: float
    mrr: float
    mr: float
    mean_rank: float
    n_queries: int
    n_tied_queries: int
    link_source: str
    map_version: str
    wall_s: float | None

    @property
    def label(self) -> str:
        return method_label(self.method)


def metric_rows(wh: Warehouse, env_id: str, run_ids: Sequence[str] | None) -> list[MetricRow]:
    """The given runs, or the newest run of each (method, shots, deblur)."""
    where = f"AND r.run_id IN {in_list(run_ids)}" if run_ids is not None else ""
    latest = ("QUALIFY row_number() OVER (PARTITION BY r.method, r.shots, r.deblur "
              "ORDER BY u.created_ns DESC, r.run_id DESC) = 1") if run_ids is None else ""
    sql = f"""
        WITH wall AS (
            SELECT json_extract_string(partition_json, '$.run_id') AS run_id,
                   arg_max(wall_s, finished_ns) AS wall_s
            FROM stage_runs
            WHERE env_id = ? AND stage = 'evaluate' AND status = 'done'
            GROUP BY ALL
        )
        SELECT r.run_id, r.method, u.model_version, r.shots, r.deblur, r.sr, r.mrr, r.mr,
               r.mean_rank, r.n_queries, r.n_tied_queries, u.link_source, u.map_version,
               w.wall_s
        FROM eval_results r
        JOIN eval_runs u ON u.env_id = r.env_id AND u.run_id = r.run_id
        LEFT JOIN wall w ON w.run_id = r.run_id
        WHERE r.env_id = ? {where}
        {latest}
    """
    rows = [MetricRow(**r) for r in wh.query(sql, [env_id, env_id, *(run_ids or [])]
                                             ).to_pylist()]
    missing = sorted(set(run_ids or ()) - {r.run_id for r in rows})
    if missing:
        raise ValueError(f"no evaluation results of runs {missing} in environment {env_id!r}")
    return sorted(rows, key=lambda r: (method_rank(r.method), r.shots or 0, r.deblur, r.run_id))


def map_version(wh: Warehouse, env_id: str) -> str | None:
    """The environment's current map; without map stage runs, the map with the most crops."""
    try:
        return current_map_version(wh.root, env_id)
    except DataError:
        t = wh.query("SELECT map_version FROM crops WHERE env_id = ? GROUP BY ALL "
                     "ORDER BY count(*) DESC, map_version LIMIT 1", [env_id])
        return str(t["map_version"][0]) if t.num_rows else None


@dataclass(frozen=True)
class Curve:
    model_version: str
    method: str
    shots: int | None
    epochs: list[dict[str, float | None]]


def training_curves(wh: Warehouse, env_id: str, limit: int = 12) -> list[Curve]:
    """The newest ``limit`` models' per-epoch losses, in method order."""
    t = wh.query("SELECT model_version, method, shots, curve_json FROM models WHERE env_id = ? "
                 "ORDER BY created_ns DESC LIMIT ?", [env_id, limit])
    curves = [Curve(r["model_version"], r["method"], r["shots"], json.loads(r["curve_json"]))
              for r in t.to_pylist()]
    return sorted((c for c in curves if c.epochs),
                  key=lambda c: (method_rank(c.method), c.shots or 0, c.model_version))


def embedded_models(wh: Warehouse, env_id: str, map_ver: str) -> list[tuple[str, str]]:
    """(model_version, method) of every model with embeddings of this map, in method order."""
    t = wh.query(
        """SELECT e.model_version, coalesce(any_value(m.method), e.model_version) AS method
           FROM (SELECT DISTINCT model_version FROM embeddings
                 WHERE env_id = ? AND map_version = ?) e
           LEFT JOIN models m ON m.env_id = ? AND m.model_version = e.model_version
           GROUP BY e.model_version""", [env_id, map_ver, env_id])
    pairs = [(r["model_version"], r["method"]) for r in t.to_pylist()]
    return sorted(pairs, key=lambda p: (method_rank(p[1]), p[0]))


@dataclass(frozen=True)
class Embeddings:
    crop_ids: list[str]
    crops: F32  # n_crops x dim, unit rows
    photo_ids: list[str]
    photos: F32


def _vectors(t: pa.Table) -> F32:
    if t.num_rows == 0:
        return np.zeros((0, 0), np.float32)
    flat = t["vector"].combine_chunks().flatten().to_numpy(zero_copy_only=False)
    return np.asarray(flat, np.float32).reshape(t.num_rows, -1)


def embeddings(wh: Warehouse, env_id: str, model_version: str, map_ver: str,
               photo_ids: Sequence[str] | None = None) -> Embeddings:
    """A model's crop vectors, and its photo vectors (all, or only ``photo_ids``)."""
    base = ("SELECT item_id, vector FROM embeddings WHERE env_id = ? AND model_version = ? "
            "AND map_version = ? AND item_kind = ?")
    keys = [env_id, model_version, map_ver]
    crops = wh.query(base + " ORDER BY item_id", [*keys, "crop"])
    pick = f" AND item_id IN {in_list(photo_ids)}" if photo_ids is not None else ""
    photos = wh.query(base + pick + " ORDER BY item_id", [*keys, "photo", *(photo_ids or [])])
    return Embeddings(crops["item_id"].to_pylist(), _vectors(crops),
                      photos["item_id"].to_pylist(), _vectors(photos))


def crop_instances(wh: Warehouse, env_id: str, map_ver: str) -> dict[str, int]:
    t = wh.query("SELECT crop_id, instance_id FROM crops WHERE env_id = ? AND map_version = ?",
                 [env_id, map_ver])
    return dict(zip(t["crop_id"].to_pylist(), t["instance_id"].to_pylist(), strict=True))


def links(wh: Warehouse, env_id: str, map_ver: str) -> dict[str, int]:
    """Photographed object name -> its map instance."""
    t = wh.query("SELECT object_name, instance_id FROM photo_links "
                 "WHERE env_id = ? AND map_version = ? ORDER BY object_name", [env_id, map_ver])
    return dict(zip(t["object_name"].to_pylist(), t["instance_id"].to_pylist(), strict=True))


@dataclass(frozen=True)
class Photo:
    photo_id: str
    object_name: str
    source_path: str


def query_photos(wh: Warehouse, env_id: str) -> list[Photo]:
    t = wh.query("SELECT photo_id, object_name, source_path FROM photos "
                 "WHERE env_id = ? AND split = 'query' ORDER BY object_name, source_path",
                 [env_id])
    return [Photo(**r) for r in t.to_pylist()]


def query_ranks(wh: Warehouse, env_id: str, run_id: str) -> dict[str, int]:
    """query photo id -> rank of its true instance in an evaluation run."""
    t = wh.query("SELECT query_id, rank FROM eval_ranks WHERE env_id = ? AND run_id = ?",
                 [env_id, run_id])
    return dict(zip(t["query_id"].to_pylist(), t["rank"].to_pylist(), strict=True))


def crop_jpegs(wh: Warehouse, env_id: str, map_ver: str, crop_ids: Sequence[str]
               ) -> dict[str, bytes]:
    t = wh.query(f"SELECT crop_id, jpeg FROM crops WHERE env_id = ? AND map_version = ? "
                 f"AND crop_id IN {in_list(crop_ids)}", [env_id, map_ver, *crop_ids])
    return dict(zip(t["crop_id"].to_pylist(), t["jpeg"].to_pylist(), strict=True))


def photo_jpegs(wh: Warehouse, env_id: str, photo_ids: Sequence[str]) -> dict[str, bytes]:
    t = wh.query(f"SELECT photo_id, image_jpeg FROM photos WHERE env_id = ? "
                 f"AND photo_id IN {in_list(photo_ids)}", [env_id, *photo_ids])
    return dict(zip(t["photo_id"].to_pylist(), t["image_jpeg"].to_pylist(), strict=True))


@dataclass(frozen=True)
class MapLayers:
    instance_ids: I32
    centroids: F64  # n x 2, metres (x, y)
    occupied: I32  # n x 3 voxel indices
    free: I32  # n x 3 voxel indices
    voxel_size: float

    @property
    def empty(self) -> bool:
        return len(self.instance_ids) == 0 and len(self.occupied) == 0 and len(self.free) == 0


def _ijk(t: pa.Table) -> I32:
    return np.column_stack([t[c].to_numpy() for c in ("ix", "iy", "iz")]).astype(np.int32) \
        if t.num_rows else np.zeros((0, 3), np.int32)


def map_layers(wh: Warehouse, env_id: str, map_ver: str) -> MapLayers:
    inst = wh.query("SELECT instance_id, cx, cy FROM instances WHERE env_id = ? "
                    "AND map_version = ? ORDER BY instance_id", [env_id, map_ver])
    vox = "SELECT voxel_size, ix, iy, iz FROM voxels WHERE env_id = ? AND map_version = ? " \
          "AND layer = ?"
    occ = wh.query(vox, [env_id, map_ver, "occupied"])
    free = wh.query(vox, [env_id, map_ver, "free"])
    sizes = pa.concat_arrays([occ["voxel_size"].combine_chunks(),
                              free["voxel_size"].combine_chunks()]).to_numpy()
    centroids = np.column_stack([inst["cx"].to_numpy(), inst["cy"].to_numpy()]) \
        if inst.num_rows else np.zeros((0, 2))
    return MapLayers(inst["instance_id"].to_numpy().astype(np.int32), centroids,
                     _ijk(occ), _ijk(free), float(sizes[0]) if len(sizes) else 0.0)


@dataclass(frozen=True)
class Quality:
    frame_blur: F64
    crop_blur: F64
    crops_per_instance: I32  # one count per map instance (zero when it has no crop)
    crop_sides: I32  # n x 2 (width, height), pixels

    @property
    def empty(self) -> bool:
        return not (len(self.frame_blur) or len(self.crop_blur) or len(self.crops_per_instance))


def quality(wh: Warehouse, env_id: str, map_ver: str | None) -> Quality:
    frames = wh.query("SELECT blur_score FROM frames WHERE env_id = ? "
                      "AND blur_score IS NOT NULL", [env_id])
    crops = wh.query("SELECT instance_id, blur_score, x1 - x0 AS w, y1 - y0 AS h FROM crops "
                     "WHERE env_id = ? AND map_version = ?", [env_id, map_ver])
    counts = wh.query(
        """SELECT coalesce(c.n, 0) AS n FROM
             (SELECT instance_id FROM instances WHERE env_id = $1 AND map_version = $2
              UNION SELECT instance_id FROM crops WHERE env_id = $1 AND map_version = $2) i
           LEFT JOIN (SELECT instance_id, count(*) AS n FROM crops
                      WHERE env_id = $1 AND map_version = $2 GROUP BY ALL) c
           USING (instance_id)""", [env_id, map_ver])
    crop_blur = crops["blur_score"].drop_null().to_numpy(zero_copy_only=False)
    sides = np.column_stack([crops["w"].to_numpy(), crops["h"].to_numpy()]).astype(np.int32) \
        if crops.num_rows else np.zeros((0, 2), np.int32)
    return Quality(frames["blur_score"].to_numpy().astype(np.float64),
                   np.asarray(crop_blur, np.float64),
                   counts["n"].to_numpy().astype(np.int32), sides)


@dataclass(frozen=True)
class TruthObject:
    name: str
    x: float
    y: float


def ground_truth_targets(path: Path) -> list[TruthObject]:
    """Targets of a generated world's ``gt/objects.json`` (the file, gt/ or the world folder),
    in the world's frame."""
    for candidate in (path, path / "objects.json", path / "gt" / "objects.json"):
        if candidate.is_file():
            records = json.loads(candidate.read_text())
            return [TruthObject(r["name"], float(r["centre"][0]), float(r["centre"][1]))
                    for r in records if r.get("is_target")]
    raise FileNotFoundError(f"no objects.json at {path}")


def targets_in_map_frame(wh: Warehouse, env_id: str, path: Path) -> tuple[list[TruthObject], bool]:
    """The targets moved into the map's frame (which starts wherever the robot's odometry
    did) by the rigid fit of the world's camera poses to the log's; the world frame when the
    world has no camera poses matching the log. The flag says whether they were aligned."""
    truth = ground_truth_targets(path)
    world = next((p for p in (path, path.parent, path.parent.parent)
                  if (p / "gt" / "camera_poses.csv").is_file()), None)
    if world is None:
        return truth, False
    gt = WorldTruth(world)
    try:
        poses = wh.query("SELECT stamp_ns, x, y, z FROM poses WHERE env_id = ?", [env_id])
        move = map_from_world(gt, poses)
    except ValueError:
        return truth, False
    out = []
    for o in gt.objects:
        if o.get("is_target"):
            c = move[:3, :3] @ np.asarray(o["centre"][:3], np.float64) + move[:3, 3]
            out.append(TruthObject(o["name"], float(c[0]), float(c[1])))
    return out, True
