"""Triangle meshes with per-corner texture coordinates, built from a few primitives.

All shapes are in metres, z up, resting on z = 0 and centred on the z axis. Texture coordinates
lie in [0, 1] for objects (one texture per object) or in metres / tile size for room surfaces.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

F64 = NDArray[np.float64]
F32 = NDArray[np.float32]
I32 = NDArray[np.int32]


@dataclass
class Mesh:
    vertices: F64  # (N, 3)
    triangles: I32  # (M, 3)
    uvs: F32  # (M, 3, 2) texture coordinates per triangle corner

    def transformed(self, t: F64) -> Mesh:
        v = self.vertices @ t[:3, :3].T + t[:3, 3]
        return Mesh(v, self.triangles, self.uvs)

    def uv_region(self, u0: float, v0: float, u1: float, v1: float) -> Mesh:
        """Squeeze [0, 1] texture coordinates into a sub-rectangle of the texture."""
        uv = self.uvs.copy()
        uv[..., 0] = u0 + np.clip(uv[..., 0], 0, 1) * (u1 - u0)
        uv[..., 1] = v0 + np.clip(uv[..., 1], 0, 1) * (v1 - v0)
        return Mesh(self.vertices, self.triangles, uv.astype(np.float32))

    @property
    def extents(self) -> F64:
        return np.asarray(self.vertices.max(0) - self.vertices.min(0), dtype=np.float64)


def merge(meshes: list[Mesh]) -> Mesh:
    verts, tris, uvs = [], [], []
    offset = 0
    for m in meshes:
        verts.append(m.vertices)
        tris.append(m.triangles + offset)
        uvs.append(m.uvs)
        offset += len(m.vertices)
    return Mesh(
        np.concatenate(verts).astype(np.float64),
        np.concatenate(tris).astype(np.int32),
        np.concatenate(uvs).astype(np.float32),
    )


def translation(x: float, y: float, z: float) -> F64:
    t = np.eye(4)
    t[:3, 3] = (x, y, z)
    return t


def rot_z(angle: float) -> F64:
    c, s = np.cos(angle), np.sin(angle)
    t = np.eye(4)
    t[:2, :2] = [[c, -s], [s, c]]
    return t


def rot_x(angle: float) -> F64:
    c, s = np.cos(angle), np.sin(angle)
    t = np.eye(4)
    t[1:3, 1:3] = [[c, -s], [s, c]]
    return t


def rot_y(angle: float) -> F64:
    c, s = np.cos(angle), np.sin(angle)
    t = np.eye(4)
    t[0, 0], t[0, 2], t[2, 0], t[2, 2] = c, s, -s, c
    return t


def _quad(corners: F64, uv_rect: tuple[float, float, float, float]) -> Mesh:
    """One rectangle (corners in order p00, p10, p11, p01) as two triangles."""
    u0, v0, u1, v1 = uv_rect
    uv = np.array([[u0, v0], [u1, v0], [u1, v1], [u0, v1]], dtype=np.float32)
    tris = np.array([[0, 1, 2], [0, 2, 3]], dtype=np.int32)
    return Mesh(corners.astype(np.float64), tris, uv[tris])


def box(
    size: tuple[float, float, float],
    center: tuple[float, float, float] = (0.0, 0.0, 0.0),
    tile: float | None = None,
    face_uv: dict[str, tuple[float, float, float, float]] | None = None,
) -> Mesh:
    """Axis-aligned box. tile: metres per texture repeat (room surfaces); face_uv: a texture
    rectangle per face name (+x, -x, +y, -y, +z, -z) for objects such as books."""
    sx, sy, sz = (s / 2 for s in size)
    cx, cy, cz = center
    faces = {
        "+x": [(sx, -sy, -sz), (sx, sy, -sz), (sx, sy, sz), (sx, -sy, sz)],
        "-x": [(-sx, sy, -sz), (-sx, -sy, -sz), (-sx, -sy, sz), (-sx, sy, sz)],
        "+y": [(sx, sy, -sz), (-sx, sy, -sz), (-sx, sy, sz), (sx, sy, sz)],
        "-y": [(-sx, -sy, -sz), (sx, -sy, -sz), (sx, -sy, sz), (-sx, -sy, sz)],
        "+z": [(-sx, -sy, sz), (sx, -sy, sz), (sx, sy, sz), (-sx, sy, sz)],
        "-z": [(-sx, sy, -sz), (sx, sy, -sz), (sx, -sy, -sz), (-sx, -sy, -sz)],
    }
    parts = []
    for name, pts in faces.items():
        corners = np.array(pts, dtype=np.float64) + np.array([cx, cy, cz])
        if face_uv is not None:
            rect = face_uv.get(name, (0.0, 0.0, 0.05, 0.05))
        elif tile is not None:
            w = float(np.linalg.norm(corners[1] - corners[0]))
            h = float(np.linalg.norm(corners[3] - corners[0]))
            # offset by the world position so neighbouring boxes do not repeat the same patch
            off = float(corners[0].sum()) / tile
            rect = (off, 0.0, off + w / tile, h / tile)
        else:
            rect = (0.0, 0.0, 1.0, 1.0)
        parts.append(_quad(corners, rect))
    return merge(parts)


def lathe(radii: F64, heights: F64, segments: int = 40, v: F64 | None = None) -> Mesh:
    """Surface of revolution of the profile (radii[i], heights[i]) about z.

    Texture u runs around the axis, v along the profile (arc length unless given)."""
    r = np.asarray(radii, dtype=np.float64)
    z = np.asarray(heights, dtype=np.float64)
    if v is None:
        seg = np.hypot(np.diff(r), np.diff(z))
        arc = np.concatenate([[0.0], np.cumsum(seg)])
        v = arc / max(arc[-1], 1e-9)
    n = len(r)
    ang = np.linspace(0.0, 2 * np.pi, segments + 1)
    verts = np.stack(
        [
            np.outer(r, np.cos(ang)),
            np.outer(r, np.sin(ang)),
            np.repeat(z[:, None], segments + 1, 1),
        ],
        axis=-1,
    ).reshape(-1, 3)
    uv = np.stack(
        [np.tile(ang / (2 * np.pi), (n, 1)), np.repeat(np.asarray(v)[:, None], segments + 1, 1)],
        axis=-1,
    ).reshape(-1, 2)
    i = np.arange(n - 1)[:, None] * (segments + 1) + np.arange(segments)[None, :]
    i = i.reshape(-1)
    a, b, c, d = i, i + 1, i + segments + 2, i + segments + 1
    tris = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)]).astype(np.int32)
    # drop triangles collapsed onto the axis
    area = np.linalg.norm(
        np.cross(verts[tris[:, 1]] - verts[tris[:, 0]], verts[tris[:, 2]] - verts[tris[:, 0]]),
        axis=1,
    )
    tris = tris[area > 1e-12]
    return Mesh(verts, tris, uv[tris].astype(np.float32))


def ellipsoid(radii: tuple[float, float, float], segments: int = 24) -> Mesh:
    """Ellipsoid centred at the origin (texture v from bottom to top)."""
    phi = np.linspace(-np.pi / 2, np.pi / 2, segments // 2 + 1)
    m = lathe(np.cos(phi), np.sin(phi), segments)
    m.vertices = m.vertices * np.asarray(radii)
    return m


def cylinder(radius: float, height: float, segments: int = 24) -> Mesh:
    """Closed cylinder from z = 0 to z = height."""
    r = np.array([0.0, radius, radius, 0.0])
    z = np.array([0.0, 0.0, height, height])
    return lathe(r, z, segments)


def tube_arc(
    major: float, minor: float, start: float, end: float, segments: int = 16, sides: int = 10
) -> Mesh:
    """Part of a torus in the x-z plane (a mug handle), centred at the origin."""
    a = np.linspace(start, end, segments + 1)
    b = np.linspace(0.0, 2 * np.pi, sides + 1)
    aa, bb = np.meshgrid(a, b, indexing="ij")
    x = (major + minor * np.cos(bb)) * np.cos(aa)
    z = (major + minor * np.cos(bb)) * np.sin(aa)
    y = minor * np.sin(bb)
    verts = np.stack([x, y, z], -1).reshape(-1, 3)
    uv = np.stack([(aa - start) / (end - start), bb / (2 * np.pi)], -1).reshape(-1, 2)
    i = (np.arange(segments)[:, None] * (sides + 1) + np.arange(sides)[None, :]).reshape(-1)
    tris = np.concatenate(
        [np.stack([i, i + sides + 1, i + sides + 2], 1), np.stack([i, i + sides + 2, i + 1], 1)]
    ).astype(np.int32)
    return Mesh(verts, tris, uv[tris].astype(np.float32))
