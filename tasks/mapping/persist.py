"""An InstanceMap as rows of the ``voxels`` and ``instances`` tables, and back."""

from __future__ import annotations

import numpy as np
import pyarrow as pa

from tasks.mapping.config import MapConfig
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
