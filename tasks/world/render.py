"""CPU ray-cast rendering with open3d: texture lookup, Lambert shading, ambient and room lights.

Each room has one ceiling light that only lights points inside the room (walls have no
transmitted light, so this stands in for shadows between rooms); optional shadow rays give
contact shadows for the phone photos.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from tasks.o3d import o3d
from tasks.world.shapes import Mesh

F32 = NDArray[np.float32]
F64 = NDArray[np.float64]
I32 = NDArray[np.int32]
U8 = NDArray[np.uint8]


@dataclass
class LightZone:
    """A box of space lit by one point light (x0, y0, x1, y1 in world metres)."""

    x0: float
    y0: float
    x1: float
    y1: float
    light: tuple[float, float, float]
    intensity: float
    tint: tuple[float, float, float] = (1.0, 1.0, 1.0)


@dataclass
class Geometry:
    mesh: Mesh  # world frame
    texture: int  # index into the texture atlas
    object_id: int  # -1 for room and furniture


@dataclass
class RenderOutput:
    rgb: F32  # HxWx3 linear radiance, about [0, 1]
    depth: F32  # HxW z-depth in metres, inf where nothing was hit
    instance: I32  # HxW object id, -1 for background


class Atlas:
    """All textures of a scene in one image, as a grid of tiles with a one-texel wrap-around
    border, so cv2.remap can sample every texture in one call (bilinear or nearest)."""

    def __init__(self, textures: U8) -> None:
        n, s = int(textures.shape[0]), int(textures.shape[1])
        self.size, self.cols = s, int(np.ceil(np.sqrt(n)))
        rows = int(np.ceil(n / self.cols))
        self.image = np.zeros((rows * (s + 2), self.cols * (s + 2), 3), np.uint8)
        for i, tex in enumerate(textures):
            r, c = divmod(i, self.cols)
            self.image[r * (s + 2) : (r + 1) * (s + 2), c * (s + 2) : (c + 1) * (s + 2)] = np.pad(
                tex, ((1, 1), (1, 1), (0, 0)), mode="wrap"
            )

    def sample(self, tex: NDArray[np.int64], uv: F32, bilinear: bool) -> F32:
        """Colours in [0, 1] at texture coordinates uv (v = 1 is the top row) of textures tex."""
        s = self.size
        row, col = np.divmod(tex, self.cols)
        x = (uv[:, 0] - np.floor(uv[:, 0])) * s + 0.5 + (col * (s + 2)).astype(np.float32)
        y = (np.ceil(uv[:, 1]) - uv[:, 1]) * s + 0.5 + (row * (s + 2)).astype(np.float32)
        mode = cv2.INTER_LINEAR if bilinear else cv2.INTER_NEAREST
        n = len(x)
        pad = -n % 1024  # remap wants maps shaped like an image with sides below 32767
        mx = np.pad(x, (0, pad)).reshape(-1, 1024)
        my = np.pad(y, (0, pad)).reshape(-1, 1024)
        out = cv2.remap(self.image, mx, my, mode).reshape(-1, 3)[:n]
        return np.asarray(out, dtype=np.float32) * np.float32(1.0 / 255.0)


def intrinsics(fx: float, fy: float, cx: float, cy: float) -> F64:
    return np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1]], dtype=np.float64)


def camera_rays(k: F64, width: int, height: int) -> F32:
    """Camera-frame ray directions with z = 1 (so the hit distance is the z-depth)."""
    u, v = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    d = np.stack([(u - k[0, 2]) / k[0, 0], (v - k[1, 2]) / k[1, 1], np.ones_like(u)], -1)
    return d.astype(np.float32)


class Renderer:
    def __init__(
        self,
        geometries: list[Geometry],
        atlas: Atlas,
        zones: list[LightZone],
        ambient: float,
        threads: int = 0,
    ) -> None:
        self.scene = o3d.t.geometry.RaycastingScene(nthreads=threads)
        self.threads = threads
        offsets, uvs, tex, obj = [0], [], [], []
        for g in geometries:
            self.scene.add_triangles(
                o3d.core.Tensor.from_numpy(np.ascontiguousarray(g.mesh.vertices, np.float32)),
                o3d.core.Tensor.from_numpy(np.ascontiguousarray(g.mesh.triangles, np.uint32)),
            )
            offsets.append(offsets[-1] + len(g.mesh.triangles))
            uvs.append(g.mesh.uvs)
            tex.append(np.full(len(g.mesh.triangles), g.texture, np.int64))
            obj.append(g.object_id)
        # one extra entry at the end stands for "no hit"
        self.prim_offset = np.array(offsets, dtype=np.int64)
        self.tri_uv = np.concatenate([*uvs, np.zeros((1, 3, 2), np.float32)]).astype(np.float32)
        self.tri_tex = np.concatenate([*tex, [0]]).astype(np.int64)
        self.object_of_geometry = np.array([*obj, -1], dtype=np.int32)
        self.atlas = atlas
        self.zone_light = np.array([[*z.light] for z in zones] + [[0, 0, 1e3]], np.float32)
        self.zone_power = np.array([z.intensity for z in zones] + [0.0], np.float32)
        self.zone_tint = np.array([[*z.tint] for z in zones] + [[1, 1, 1]], np.float32)
        self.ambient = ambient
        self._zone_grid(zones)

    def _zone_grid(self, zones: list[LightZone], cell: float = 0.05) -> None:
        """Zone index on a 5 cm grid over the floor plan, so shading needs one lookup."""
        self.grid_x0 = min(z.x0 for z in zones) - 1.0
        self.grid_y0 = min(z.y0 for z in zones) - 1.0
        nx = int((max(z.x1 for z in zones) + 1.0 - self.grid_x0) / cell) + 1
        ny = int((max(z.y1 for z in zones) + 1.0 - self.grid_y0) / cell) + 1
        xs = self.grid_x0 + (np.arange(nx) + 0.5) * cell
        ys = self.grid_y0 + (np.arange(ny) + 0.5) * cell
        gx, gy = np.meshgrid(xs, ys, indexing="ij")
        grid = np.full((nx, ny), len(zones), np.int64)
        for i, z in enumerate(zones):
            grid[(gx >= z.x0) & (gx <= z.x1) & (gy >= z.y0) & (gy <= z.y1)] = i
        self.grid, self.cell = grid, cell

    def cast(self, origins: F32, dirs: F32) -> dict[str, NDArray[Any]]:
        rays = np.empty((len(dirs), 6), np.float32)
        rays[:, :3] = origins
        rays[:, 3:] = dirs
        hits = self.scene.cast_rays(o3d.core.Tensor.from_numpy(rays), nthreads=self.threads)
        return {k: v.numpy() for k, v in hits.items()}

    def render(
        self,
        k: F64,
        world_t_cam: F64,
        width: int,
        height: int,
        shadows: bool = False,
        bilinear: bool = True,
        rays: F32 | None = None,
    ) -> RenderOutput:
        cam = (camera_rays(k, width, height) if rays is None else rays).reshape(-1, 3)
        r = world_t_cam[:3, :3].astype(np.float32)
        # rotate the rays (camera z = 1) column by column: much faster than a (N,3)x(3,3) matmul
        dirs = cam[:, 0:1] * r[:, 0] + cam[:, 1:2] * r[:, 1] + r[:, 2]
        origins = np.broadcast_to(world_t_cam[:3, 3].astype(np.float32), dirs.shape)
        hits = self.cast(origins, dirs)
        t = hits["t_hit"]
        hit = np.isfinite(t)
        gid = np.where(hit, hits["geometry_ids"].astype(np.int64), len(self.prim_offset) - 1)
        prim = self.prim_offset[gid] + np.where(hit, hits["primitive_ids"].astype(np.int64), 0)
        rgb = self._shade(hits, prim, np.where(hit, t, 0.0), origins, dirs, shadows, bilinear)
        rgb *= hit[:, None]
        instance = self.object_of_geometry[gid]
        return RenderOutput(
            rgb.reshape(height, width, 3),
            t.reshape(height, width).astype(np.float32),
            instance.reshape(height, width),
        )

    def albedo(self, prim: NDArray[np.int64], bary: F32, bilinear: bool) -> F32:
        """Texture colour at the hit points (barycentric interpolation of corner uvs)."""
        uvc = self.tri_uv[prim]
        w0 = 1.0 - bary[:, 0] - bary[:, 1]
        uv = uvc[:, 0] * w0[:, None] + uvc[:, 1] * bary[:, 0:1] + uvc[:, 2] * bary[:, 1:2]
        return self.atlas.sample(self.tri_tex[prim], uv, bilinear)

    def _shade(
        self,
        hits: dict[str, NDArray[Any]],
        prim: NDArray[np.int64],
        t: F32,
        origins: F32,
        dirs: F32,
        shadows: bool,
        bilinear: bool,
    ) -> F32:
        albedo = self.albedo(prim, hits["primitive_uvs"], bilinear)
        n = np.nan_to_num(hits["primitive_normals"])
        facing = np.einsum("ij,ij->i", n, dirs)
        n = n * np.where(facing > 0, -1.0, 1.0).astype(np.float32)[:, None]
        p = origins + t[:, None] * dirs
        ix = np.clip(
            ((p[:, 0] - self.grid_x0) / self.cell).astype(np.int64), 0, self.grid.shape[0] - 1
        )
        iy = np.clip(
            ((p[:, 1] - self.grid_y0) / self.cell).astype(np.int64), 0, self.grid.shape[1] - 1
        )
        zone = self.grid[ix, iy]
        to_light = self.zone_light[zone] - p
        d2 = np.einsum("ij,ij->i", to_light, to_light)
        lam = np.maximum(np.einsum("ij,ij->i", n, to_light), 0.0) / np.sqrt(d2 + 1e-9)
        direct = self.zone_power[zone] * lam / (1.0 + d2 / 6.0)
        if shadows:
            rays = np.ascontiguousarray(np.concatenate([p + n * 2e-3, to_light], -1), np.float32)
            blocked = self.scene.test_occlusions(
                o3d.core.Tensor.from_numpy(rays), tnear=1e-3, tfar=0.999, nthreads=self.threads
            ).numpy()
            direct = np.where(blocked, direct * 0.25, direct)
        # a little light from all sides, stronger on upward faces (light bounced off the ceiling)
        ambient = self.ambient * (0.8 + 0.2 * n[:, 2])
        shade = (ambient + direct)[:, None] * self.zone_tint[zone]
        out: F32 = (albedo * shade).astype(np.float32)
        return out
