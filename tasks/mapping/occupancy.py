"""Coarse occupancy layer and the floor-level free-space grid that navigation goals are drawn from.

Occupied voxels come from depth points. A floor column is free when the floor was seen there
and nothing was seen between step height and robot height above it: seeing the floor proves
the line of sight was clear, so no ray carving is needed.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from tasks.mapping.voxel_keys import lookup, pack, unique_sorted, unpack, voxel_indices

I32 = NDArray[np.int32]
I64 = NDArray[np.int64]
F64 = NDArray[np.float64]

OCCUPIED = 1
FREE = 2


class OccupancyLayer:
    def __init__(self, voxel_size: float) -> None:
        self.voxel_size = voxel_size
        self._keys: I64 = np.empty(0, dtype=np.int64)
        self._hits: I32 = np.empty(0, dtype=np.int32)

    def add_points(self, points_world: F64) -> None:
        """Count one hit per voxel per call."""
        self.add_keys(unique_sorted(pack(voxel_indices(points_world, self.voxel_size)))[0])

    def add_keys(self, keys: I64) -> None:
        """add_points with the points' distinct voxel keys, ascending."""
        pos = lookup(self._keys, keys, ascending=True)
        self._hits[pos[pos >= 0]] += 1
        new = keys[pos < 0]
        if len(new):
            at = np.searchsorted(self._keys, new)
            self._keys = np.insert(self._keys, at, new)
            self._hits = np.insert(self._hits, at, np.ones(len(new), dtype=np.int32))

    def occupied(self) -> I32:
        return unpack(self._keys)

    def hits(self) -> I32:
        return self._hits.copy()

    @classmethod
    def from_voxels(cls, voxel_size: float, ijk: I32, hits: I32) -> OccupancyLayer:
        layer = cls(voxel_size)
        keys = pack(ijk)
        order = np.argsort(keys, kind="stable")
        layer._keys = keys[order]
        layer._hits = hits[order].astype(np.int32)
        return layer


def estimate_floor_z(occupied_ijk: I32, voxel_size: float) -> float:
    """Centre height of the most populated voxel level: the floor in a home-sized map."""
    if len(occupied_ijk) == 0:
        return 0.0
    levels, counts = np.unique(occupied_ijk[:, 2], return_counts=True)
    return float((levels[np.argmax(counts)] + 0.5) * voxel_size)


@dataclass(frozen=True)
class FloorGrid:
    """Free floor cells: free[a, b] is the column (origin_ij[0] + a, origin_ij[1] + b)."""

    origin_ij: tuple[int, int]
    cell: float
    floor_z: float
    free: NDArray[np.bool_]

    def cell_centres(self, cells: NDArray[np.integer]) -> F64:
        ij = cells + np.asarray(self.origin_ij)
        xy = (ij + 0.5) * self.cell
        return np.column_stack([xy, np.full(len(xy), self.floor_z)])

    def free_point_near(
        self,
        xy: tuple[float, float],
        max_dist: float = 1.0,
        start_xy: tuple[float, float] | None = None,
    ) -> F64 | None:
        """Nearest free cell centre within max_dist of xy that is connected to start_xy (or,
        without a start, to the largest free region); None when there is none."""
        if not self.free.any():
            return None
        n, comp = cv2.connectedComponents(self.free.astype(np.uint8), connectivity=4)
        if start_xy is not None:
            a, b = self._cell_of(start_xy)
            inside = 0 <= a < self.free.shape[0] and 0 <= b < self.free.shape[1]
            region = int(comp[a, b]) if inside else 0
            if region == 0:
                return None
        else:
            sizes = np.bincount(comp.ravel(), minlength=n)
            sizes[0] = 0
            region = int(np.argmax(sizes))
        cells = np.argwhere(comp == region)
        centres = self.cell_centres(cells)
        dist = np.hypot(centres[:, 0] - xy[0], centres[:, 1] - xy[1])
        if dist.min() > max_dist:
            return None
        return np.asarray(centres[int(np.argmin(dist))], dtype=np.float64)

    def _cell_of(self, xy: tuple[float, float]) -> tuple[int, int]:
        i = int(np.floor(xy[0] / self.cell)) - self.origin_ij[0]
        j = int(np.floor(xy[1] / self.cell)) - self.origin_ij[1]
        return i, j


def floor_grid(
    occupied_ijk: I32, voxel_size: float, floor_z: float, step_height: float, robot_height: float
) -> FloorGrid:
    centre_z = (occupied_ijk[:, 2] + 0.5) * voxel_size - floor_z
    is_floor = np.abs(centre_z) <= voxel_size
    is_obstacle = (centre_z > step_height) & (centre_z <= robot_height)
    if not is_floor.any():
        return FloorGrid((0, 0), voxel_size, floor_z, np.zeros((0, 0), dtype=bool))
    xy = occupied_ijk[:, :2]
    lo = xy[is_floor].min(axis=0)
    shape = tuple(int(v) for v in xy[is_floor].max(axis=0) - lo + 1)
    free = np.zeros(shape, dtype=bool)
    floor_cells = xy[is_floor] - lo
    free[floor_cells[:, 0], floor_cells[:, 1]] = True
    blocked = xy[is_obstacle] - lo
    keep = np.all((blocked >= 0) & (blocked < np.asarray(shape)), axis=1)
    free[blocked[keep, 0], blocked[keep, 1]] = False
    return FloorGrid((int(lo[0]), int(lo[1])), voxel_size, floor_z, free)


def free_voxels(grid: FloorGrid, step_height: float) -> I32:
    """One free voxel per free floor cell, at the lowest level of the obstacle band."""
    cells = np.argwhere(grid.free) + np.asarray(grid.origin_ij)
    level = int(np.floor((grid.floor_z + step_height) / grid.cell - 0.5)) + 1
    return np.column_stack([cells, np.full(len(cells), level)]).astype(np.int32)
