"""Real scanned meshes (mesh.obj + texture.jpg per folder) and a stable resting pose for each.

The up axis differs between scans, so each mesh is turned onto the convex-hull face that keeps
its centre of mass lowest while the centre still projects inside the contact polygon.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from tasks.o3d import o3d
from tasks.world.camera_effects import decode_jpeg
from tasks.world.shapes import Mesh

F64 = NDArray[np.float64]
U8 = NDArray[np.uint8]

# Class of each scanned object (by name without source prefix); the others are boxes.
ASSET_CLASSES: dict[str, str] = {
    "alphabet_soup": "can",
    "tomato_sauce": "can",
    "master_chef_can": "can",
    "tomato_soup_can": "can",
    "tuna_fish_can": "can",
    "potted_meat_can": "can",
    "bbq_sauce": "bottle",
    "ketchup": "bottle",
    "mustard_bottle": "bottle",
    "salad_dressing": "bottle",
    "new_salad_dressing": "bottle",
    "milk": "bottle",
    "orange_juice": "bottle",
    "glazed_rim_porcelain_ramekin": "bowl",
    "chefmate_8_frypan": "pan",
    "banana": "fruit",
    "power_drill": "tool",
    "scissors": "tool",
}


@dataclass
class Asset:
    name: str
    cls: str
    mesh: Mesh  # resting on z = 0, centred in x/y
    texture: U8


def asset_class(name: str) -> str:
    key = re.sub(r"^\d+_", "", name.split("_", 1)[-1])
    return ASSET_CLASSES.get(key, "box")


def _rotation_taking(a: F64, b: F64) -> F64:
    """Rotation matrix turning unit vector a onto unit vector b."""
    v = np.cross(a, b)
    c = float(np.dot(a, b))
    if np.linalg.norm(v) < 1e-9:
        if c > 0:
            return np.eye(3)
        axis = np.array([1.0, 0.0, 0.0]) if abs(a[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        axis = axis - a * np.dot(axis, a)
        axis /= np.linalg.norm(axis)
        return np.asarray(2 * np.outer(axis, axis) - np.eye(3), dtype=np.float64)
    k = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.asarray(np.eye(3) + k + k @ k / (1 + c), dtype=np.float64)


def _margin(pt: F64, poly: F64) -> float:
    """Signed distance from pt to the edge of the convex hull of poly (positive inside)."""
    hull = cv2.convexHull(poly.astype(np.float32))
    return float(cv2.pointPolygonTest(hull, (float(pt[0]), float(pt[1])), True))


def stable_rotation(vertices: F64) -> F64:
    """3x3 rotation putting the mesh on its most stable convex-hull face.

    Most stable = largest tipping angle atan(margin / height): the centre of mass must be
    pushed this far over before the object falls. It stands a can upright (on its side it
    would roll) and lays a flat bottle down."""
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(vertices))
    hull, _ = pc.compute_convex_hull()
    hv = np.asarray(hull.vertices)
    ht = np.asarray(hull.triangles)
    # centre of mass of the solid hull (tetrahedra from its first vertex)
    a, b, c = hv[ht[:, 0]], hv[ht[:, 1]], hv[ht[:, 2]]
    o = hv[0]
    vol = np.einsum("ij,ij->i", a - o, np.cross(b - o, c - o)) / 6
    com = ((o + a + b + c) / 4 * vol[:, None]).sum(0) / vol.sum()
    normals = np.cross(b - a, c - a)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True) + 1e-12
    best, best_angle = np.eye(3), -np.inf
    for n in np.unique(np.round(normals, 3), axis=0):
        n = n / np.linalg.norm(n)
        s = hv @ n
        contact = hv[s > s.max() - 0.002]
        if len(contact) < 3:
            continue
        rot = _rotation_taking(n, np.array([0.0, 0.0, -1.0]))
        margin = _margin((rot @ com)[:2], (contact @ rot.T)[:, :2])
        angle = float(np.arctan2(margin, s.max() - com @ n))
        if margin > 0 and angle > best_angle:
            best, best_angle = rot, angle
    return best


def load_asset(folder: Path, texture_size: int) -> Asset:
    m = o3d.io.read_triangle_mesh(folder / "mesh.obj", enable_post_processing=False)
    v = np.asarray(m.vertices, dtype=np.float64)
    tris = np.asarray(m.triangles, dtype=np.int32)
    uv = np.asarray(m.triangle_uvs, dtype=np.float32).reshape(-1, 3, 2)
    if len(uv) != len(tris):
        uv = np.zeros((len(tris), 3, 2), np.float32)
    v = v @ stable_rotation(v).T
    lo, hi = v.min(0), v.max(0)
    v = v - [(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]]
    # OBJ texture v runs bottom-up, the convention the generated textures follow too
    full = decode_jpeg((folder / "texture.jpg").read_bytes())
    tex = cv2.resize(full, (texture_size, texture_size), interpolation=cv2.INTER_AREA)
    return Asset(
        folder.name, asset_class(folder.name), Mesh(v, tris, uv), np.asarray(tex, np.uint8)
    )


def load_assets(root: Path, texture_size: int) -> list[Asset]:
    folders = sorted(p for p in root.iterdir() if (p / "mesh.obj").is_file())
    return [load_asset(f, texture_size) for f in folders]
