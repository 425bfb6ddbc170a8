"""Per-frame instance masks: cast camera rays against the exposed faces of the instance voxels.

Each voxel is drawn as a voxel-sized cube centred on the mean of its points rather than on the
voxel centre, which keeps silhouettes within about a quarter voxel of the surface. Rays are cast
at a reduced resolution and the result repeated up to full size. With the frame's depth, a
pixel keeps a label only where a map surface lies within the tolerance of the measured depth:
instances hidden behind unmapped surfaces (walls, furniture) do not leak, and where the first
hit is in front of the measured surface the ray is cast again from just before that surface.
"""

from __future__ import annotations

import weakref

import numpy as np
from numpy.typing import NDArray

from tasks.mapping.instance_map import InstanceMap, Intrinsics
from tasks.mapping.voxel_keys import lookup, pack
from tasks.o3d import o3d

I32 = NDArray[np.int32]
F32 = NDArray[np.float32]
F64 = NDArray[np.float64]

# For each face direction: the 4 cube corners of that face, in order around it.
_FACES: tuple[tuple[tuple[int, int, int], tuple[tuple[int, int, int], ...]], ...] = (
    ((1, 0, 0), ((1, 0, 0), (1, 1, 0), (1, 1, 1), (1, 0, 1))),
    ((-1, 0, 0), ((0, 0, 0), (0, 0, 1), (0, 1, 1), (0, 1, 0))),
    ((0, 1, 0), ((0, 1, 0), (0, 1, 1), (1, 1, 1), (1, 1, 0))),
    ((0, -1, 0), ((0, 0, 0), (1, 0, 0), (1, 0, 1), (0, 0, 1))),
    ((0, 0, 1), ((0, 0, 1), (1, 0, 1), (1, 1, 1), (0, 1, 1))),
    ((0, 0, -1), ((0, 0, 0), (0, 1, 0), (1, 1, 0), (1, 0, 0))),
)


class InstanceRenderer:
    """Ray-casting scene built once from a map's instance voxels."""

    def __init__(self, ijk: I32, ids: I32, centres: F64, voxel_size: float) -> None:
        keys = np.sort(pack(ijk))
        vertices, triangle_ids = [], []
        for step, corners in _FACES:
            exposed = lookup(keys, pack(ijk + np.asarray(step, dtype=np.int32))) < 0
            offsets = (np.asarray(corners, dtype=np.float64) - 0.5) * voxel_size
            vertices.append((centres[exposed][:, None, :] + offsets[None]).reshape(-1, 3))
            triangle_ids.append(np.repeat(ids[exposed], 2))
        verts = np.concatenate(vertices).astype(np.float32)
        n_quads = len(verts) // 4
        first = np.arange(n_quads, dtype=np.int32)[:, None] * 4
        tris = (first + np.array([0, 1, 2, 0, 2, 3], dtype=np.int32)).reshape(-1, 3)
        # Instance id per triangle, then 0 for a miss (a primitive id of INVALID_ID, clipped).
        self._triangle_ids: I32 = np.append(np.concatenate(triangle_ids), 0).astype(np.int32)
        self._scene = o3d.t.geometry.RaycastingScene()
        if len(tris):
            self._scene.add_triangles(
                o3d.core.Tensor.from_numpy(verts),
                o3d.core.Tensor.from_numpy(np.ascontiguousarray(tris, dtype=np.uint32)),
            )
        self._empty = len(tris) == 0
        self._grid: (
            tuple[tuple[Intrinsics, int, int, int], NDArray[np.intp], NDArray[np.intp], F32] | None
        ) = None

    def render(
        self,
        intrinsics: Intrinsics,
        width: int,
        height: int,
        camera_to_world: NDArray[np.floating],
        depth_m: NDArray[np.floating] | None = None,
        depth_tolerance_m: float = 0.05,
        downsample: int = 2,
        upsample: bool = True,
    ) -> I32:
        """Instance ids per pixel; with ``upsample=False`` the 1/downsample grid of ray samples
        (sample (i, j) covers pixels [i*f, (i+1)*f) x [j*f, (j+1)*f))."""
        f = downsample
        if self._empty:
            shape = (height, width) if upsample else (-(-height // f), -(-width // f))
            return np.zeros(shape, dtype=np.int32)
        u, v, dirs = self._ray_grid(intrinsics, width, height, f)
        t = np.asarray(camera_to_world, dtype=np.float32)
        rays = np.empty((len(v), len(u), 6), dtype=np.float32)
        rays[..., :3] = t[:3, 3]
        np.matmul(dirs, t[:3, :3].T, out=rays[..., 3:])
        t_hit, small = self._cast(rays)  # t_hit is camera depth: the directions have unit z
        if depth_m is not None:
            measured = np.asarray(depth_m, dtype=np.float32)[v][:, u]
            valid = measured > 0
            retry = valid & (t_hit < measured - depth_tolerance_m)
            start = measured[retry] - depth_tolerance_m
            again = rays[retry]
            again[:, :3] += again[:, 3:] * start[:, None]
            t_again, ids_again = self._cast(again)
            t_hit[retry], small[retry] = t_again + start, ids_again
            small[valid & (np.abs(t_hit - measured) > depth_tolerance_m)] = 0
        if not upsample:
            return small
        full = np.broadcast_to(small[:, None, :, None], (len(v), f, len(u), f))
        return np.ascontiguousarray(full.reshape(len(v) * f, len(u) * f)[:height, :width])

    def _ray_grid(
        self, intrinsics: Intrinsics, width: int, height: int, f: int
    ) -> tuple[NDArray[np.intp], NDArray[np.intp], F32]:
        """Sample columns, rows and camera-frame ray directions (unit z) for one block size."""
        key = (intrinsics, width, height, f)
        if self._grid is None or self._grid[0] != key:
            fx, fy, cx, cy = intrinsics
            # One ray through the centre of each f x f block; it also picks the measured depth.
            u = np.minimum(np.arange(0, width, f) + f // 2, width - 1)
            v = np.minimum(np.arange(0, height, f) + f // 2, height - 1)
            dirs = np.ones((len(v), len(u), 3), dtype=np.float32)
            dirs[..., 0] = ((u - cx) / fx)[None, :]
            dirs[..., 1] = ((v - cy) / fy)[:, None]
            self._grid = (key, u, v, dirs)
        return self._grid[1], self._grid[2], self._grid[3]

    def _cast(self, rays: F32) -> tuple[F32, I32]:
        hit = self._scene.cast_rays(o3d.core.Tensor.from_numpy(np.ascontiguousarray(rays)))
        primitive = np.minimum(hit["primitive_ids"].numpy(), len(self._triangle_ids) - 1)
        return hit["t_hit"].numpy(), self._triangle_ids[primitive]


_RENDERERS: weakref.WeakKeyDictionary[InstanceMap, tuple[int, InstanceRenderer]] = (
    weakref.WeakKeyDictionary()
)


def renderer_for(instance_map: InstanceMap) -> InstanceRenderer:
    """The map's renderer, rebuilt only when the map changed since the last call."""
    cached = _RENDERERS.get(instance_map)
    if cached is not None and cached[0] == instance_map.revision:
        return cached[1]
    ijk, ids = instance_map.instance_voxels()
    centres = instance_map.instance_points()
    renderer = InstanceRenderer(ijk, ids, centres, instance_map.config.voxel_size)
    _RENDERERS[instance_map] = (instance_map.revision, renderer)
    return renderer


def render_instance_mask(
    map: InstanceMap,
    intrinsics: Intrinsics,
    width: int,
    height: int,
    camera_to_world: NDArray[np.floating],
    depth_m: NDArray[np.floating] | None,
    depth_tolerance_m: float = 0.05,
    downsample: int = 2,
) -> I32:
    """int32 HxW instance ids (0 none) of the first voxel each pixel's ray hits."""
    return renderer_for(map).render(
        intrinsics, width, height, camera_to_world, depth_m, depth_tolerance_m, downsample
    )
