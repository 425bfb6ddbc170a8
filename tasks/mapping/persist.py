"""An InstanceMap as rows of the ``voxels`` and ``instances`` tables and back; match records."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
from numpy.typing import NDArray

from tasks.mapping.config import MapConfig
from tasks.mapping.identity import MapInstances, Relabelling
from tasks.mapping.instance_map import InstanceMap


def map_tables(
    m: InstanceMap, env_id: str, map_version: str, fingerprint: str
) -> tuple[pa.Table, pa.Table]:
    """(voxels, instances): instance voxels with their surface points, then occupied, then free."""
    arrays = m.to_arrays()
    ijk = np.asarray(arrays["instance_ijk"], np.int32)
    pts = np.asarray(arrays["instance_points"], np.float32)
    occ = np.asarray(arrays["occupied_ijk"], np.int32)
    hits = np.asarray(arrays["occupied_hits"], np.int32)
    occ_all, state = m.occupancy_voxels()
    free = np.asarray(occ_all[state == 2], np.int32)
    n_i, n_o, n_f = len(ijk), len(occ), len(free)
    n = n_i + n_o + n_f
    cat = np.concatenate([ijk.reshape(-1, 3), occ.reshape(-1, 3), free.reshape(-1, 3)])
    none_f = pa.nulls(n_o + n_f, pa.float32())

    def col_f(i: int) -> pa.Array:
        return pa.concat_arrays([pa.array(pts[:, i], pa.float32()), none_f])

    voxels = pa.table(
        {
            "robot_id": pa.nulls(n, pa.string()),
            "env_id": [env_id] * n,
            "log_id": pa.nulls(n, pa.string()),
            "map_version": [map_version] * n,
            "layer": ["instance"] * n_i + ["occupied"] * n_o + ["free"] * n_f,
            "voxel_size": [m.config.voxel_size] * n_i + [m.config.occupancy_voxel] * (n_o + n_f),
            "ix": cat[:, 0],
            "iy": cat[:, 1],
            "iz": cat[:, 2],
            "instance_id": pa.concat_arrays(
                [pa.array(arrays["instance_ids"], pa.int32()), pa.nulls(n_o + n_f, pa.int32())]
            ),
            "px": col_f(0),
            "py": col_f(1),
            "pz": col_f(2),
            "hits": pa.concat_arrays(
                [pa.nulls(n_i, pa.int32()), pa.array(hits, pa.int32()), pa.nulls(n_f, pa.int32())]
            ),
            "fingerprint": [fingerprint] * n,
        }
    )
    summaries = m.instances()
    k = len(summaries)
    instances = pa.table(
        {
            "robot_id": pa.nulls(k, pa.string()),
            "env_id": [env_id] * k,
            "map_version": [map_version] * k,
            "instance_id": [s.instance_id for s in summaries],
            "voxel_count": [s.voxel_count for s in summaries],
            **{f"c{a}": [s.centroid[i] for s in summaries] for i, a in enumerate("xyz")},
            **{f"min_{a}": [s.bbox_min[i] for s in summaries] for i, a in enumerate("xyz")},
            **{f"max_{a}": [s.bbox_max[i] for s in summaries] for i, a in enumerate("xyz")},
            "n_observations": [s.n_observations for s in summaries],
            "class_name": pa.array([s.class_name for s in summaries], pa.string()),
            "fingerprint": [fingerprint] * k,
        }
    )
    return voxels, instances


def load_map(voxels: pa.Table, instances: pa.Table, config: MapConfig) -> InstanceMap:
    """Rebuild the map a crops stage renders from (instance and occupied layers)."""
    layer = np.asarray(voxels.column("layer").to_numpy(zero_copy_only=False))
    ijk = np.stack([voxels.column(c).to_numpy() for c in ("ix", "iy", "iz")], axis=1)
    inst = layer == "instance"
    occ = layer == "occupied"
    order = instances.sort_by("instance_id")
    arrays = {
        "voxel_size": np.array([config.voxel_size]),
        "occupancy_voxel": np.array([config.occupancy_voxel]),
        "instance_ijk": ijk[inst].astype(np.int32),
        "instance_ids": voxels.column("instance_id")
        .to_numpy(zero_copy_only=False)[inst]
        .astype(np.int32),
        "instance_points": np.stack(
            [voxels.column(c).to_numpy(zero_copy_only=False)[inst] for c in ("px", "py", "pz")],
            axis=1,
        ).astype(np.float32),
        "occupied_ijk": ijk[occ].astype(np.int32),
        "occupied_hits": voxels.column("hits").to_numpy(zero_copy_only=False)[occ].astype(np.int32),
        "summary_ids": order.column("instance_id").to_numpy().astype(np.int32),
        "summary_observations": order.column("n_observations").to_numpy().astype(np.int32),
    }
    return InstanceMap.from_arrays(arrays, config)


def instance_layer(
    voxels: pa.Table,
) -> tuple[NDArray[np.int32], NDArray[np.int32], NDArray[np.float32]]:
    """(ijk, instance ids, surface points) of a map version's instance voxels."""
    inst = voxels.filter(pc.equal(voxels["layer"], "instance"))
    ijk = np.stack([inst[c].to_numpy() for c in ("ix", "iy", "iz")], axis=1).astype(np.int32)
    ids = inst["instance_id"].to_numpy().astype(np.int32)
    pts = np.stack([inst[c].to_numpy() for c in ("px", "py", "pz")], axis=1).astype(np.float32)
    return ijk.reshape(-1, 3), ids, pts.reshape(-1, 3)


def map_instances(
    voxels: pa.Table,
    instances: pa.Table,
    histograms: Mapping[int, NDArray[np.float32]],
    voxel_size: float,
) -> MapInstances:
    """What instance matching compares of a map version; ``voxel_size`` is the instance voxel
    edge when the table holds no instance voxel to tell it."""
    ijk, ids, _ = instance_layer(voxels)
    sizes = voxels.filter(pc.equal(voxels["layer"], "instance"))["voxel_size"]
    size = float(sizes[0].as_py()) if len(sizes) else voxel_size
    centroids = {
        int(r["instance_id"]): (float(r["cx"]), float(r["cy"]), float(r["cz"]))
        for r in instances.select(["instance_id", "cx", "cy", "cz"]).to_pylist()
    }
    return MapInstances(size, ijk, ids, centroids, dict(histograms))


def relabel(table: pa.Table, stable_ids: Mapping[int, int]) -> pa.Table:
    """``table`` with its instance_id column mapped through ``stable_ids`` (nulls stay null)."""
    built = sorted(stable_ids)
    at = pc.index_in(table["instance_id"], value_set=pa.array(built, pa.int32()))
    mapped = pc.take(pa.array([stable_ids[i] for i in built], pa.int32()), at)
    return table.set_column(table.schema.get_field_index("instance_id"), "instance_id", mapped)


def matches_table(
    relabelling: Relabelling,
    env_id: str,
    map_version: str,
    previous_map_version: str | None,
    histograms: Mapping[int, NDArray[np.float32]],
    fingerprint: str,
) -> pa.Table:
    """Rows of ``instance_matches``; ``histograms`` are keyed by the built (not stable) ids."""
    rows = relabelling.matches
    n = len(rows)
    hists = [
        histograms[m.built_id].tolist()
        if m.built_id is not None and m.built_id in histograms
        else None
        for m in rows
    ]
    return pa.table(
        {
            "robot_id": pa.nulls(n, pa.string()),
            "env_id": [env_id] * n,
            "map_version": [map_version] * n,
            "instance_id": pa.array([m.instance_id for m in rows], pa.int32()),
            "previous_map_version": pa.array([previous_map_version] * n, pa.string()),
            "previous_instance_id": pa.array([m.previous_id for m in rows], pa.int32()),
            "status": pa.array([m.status for m in rows], pa.string()),
            "overlap_iou": pa.array([m.overlap_iou for m in rows], pa.float64()),
            "appearance_score": pa.array([m.appearance for m in rows], pa.float64()),
            "color_hist": pa.array(hists, pa.list_(pa.float32())),
            "fingerprint": [fingerprint] * n,
        }
    )


def match_histograms(matches: pa.Table) -> dict[int, NDArray[np.float32]]:
    """Instance id -> colour histogram of the map version an ``instance_matches`` table is of."""
    out = {}
    for r in matches.select(["instance_id", "color_hist"]).to_pylist():
        if r["instance_id"] is not None and r["color_hist"] is not None:
            out[int(r["instance_id"])] = np.asarray(r["color_hist"], dtype=np.float32)
    return out
