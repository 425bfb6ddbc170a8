"""Ground truth files beside the world (never read by the pipeline itself).

gt/objects.json          id, name, class, is_target, pose (world_T_object 4x4), extents, ...
gt/meshes/<name>.ply     object surface as a triangle mesh, world frame, metres
gt/points/<name>.ply     uniform surface samples (about 1 per 4 mm^2), world frame
gt/masks/<frame>.png     16-bit instance mask per robot frame: 0 = background, else object id + 1
gt/camera_poses.csv      frame, stamp_ns, world_T_camera (camera optical frame, row-major 4x4)
gt/lidar_poses.csv       scan, stamp_ns, world_T_lidar
gt/base_poses.csv        sample, stamp_ns, world_T_base_link (at the odometry rate)
gt/photos.json           every phone photo: file, object, kind, pose, intrinsics, EXIF orientation
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from tasks.world.placement import WorldObject
from tasks.world.shapes import Mesh

F64 = NDArray[np.float64]
F32 = NDArray[np.float32]

MASK_OFFSET = 1  # mask value = object id + MASK_OFFSET; 0 is background


def write_ply_mesh(path: Path, mesh: Mesh) -> None:
    v = mesh.vertices.astype("<f4")
    header = (
        f"ply\nformat binary_little_endian 1.0\nelement vertex {len(v)}\n"
        "property float x\nproperty float y\nproperty float z\n"
        f"element face {len(mesh.triangles)}\nproperty list uchar int vertex_indices\n"
        "end_header\n"
    )
    faces = np.zeros(len(mesh.triangles), dtype=[("n", "u1"), ("i", "<i4", (3,))])
    faces["n"] = 3
    faces["i"] = mesh.triangles
    path.write_bytes(header.encode() + v.tobytes() + faces.tobytes())


def write_ply_points(path: Path, points: F32) -> None:
    p = np.ascontiguousarray(points, dtype="<f4")
    header = (
        f"ply\nformat binary_little_endian 1.0\nelement vertex {len(p)}\n"
        "property float x\nproperty float y\nproperty float z\nend_header\n"
    )
    path.write_bytes(header.encode() + p.tobytes())


def sample_surface(mesh: Mesh, rng: np.random.Generator, per_m2: float = 250_000) -> F32:
    v = mesh.vertices[mesh.triangles]
    area = np.linalg.norm(np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0]), axis=1) / 2
    n = max(100, int(area.sum() * per_m2))
    tri = rng.choice(len(area), n, p=area / area.sum())
    a, b = rng.random(n), rng.random(n)
    flip = a + b > 1
    a, b = np.where(flip, 1 - a, a), np.where(flip, 1 - b, b)
    pts = v[tri, 0] + a[:, None] * (v[tri, 1] - v[tri, 0]) + b[:, None] * (v[tri, 2] - v[tri, 0])
    return np.asarray(pts, dtype=np.float32)


def object_record(o: WorldObject) -> dict[str, Any]:
    return {
        "id": o.id,
        "name": o.name,
        "class": o.cls,
        "is_target": o.is_target,
        "source": o.source,
        "shape_key": o.shape_key,
        "surface": o.surface,
        "pose": np.round(o.pose, 6).tolist(),
        "extents": np.round(o.extents, 5).tolist(),
        "centre": np.round(o.centre_world, 5).tolist(),
        "mesh": f"gt/meshes/{o.name}.ply",
        "points": f"gt/points/{o.name}.ply",
    }


def write_objects(gt: Path, objects: list[WorldObject], seed: int) -> None:
    (gt / "meshes").mkdir(parents=True, exist_ok=True)
    (gt / "points").mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng([seed, 20])
    for o in objects:
        world_mesh = o.mesh.transformed(o.pose)
        write_ply_mesh(gt / "meshes" / f"{o.name}.ply", world_mesh)
        write_ply_points(gt / "points" / f"{o.name}.ply", sample_surface(world_mesh, rng))


def encode_mask(instance: NDArray[np.int32]) -> bytes:
    mask = np.where(instance >= 0, instance + MASK_OFFSET, 0).astype(np.uint16)
    ok, buf = cv2.imencode(".png", mask)
    if not ok:
        raise RuntimeError("PNG encoding failed")
    return bytes(buf.tobytes())


def write_pose_csv(path: Path, key: str, rows: list[tuple[int, int, F64]]) -> None:
    with path.open("w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow([key, "stamp_ns", *(f"m{r}{c}" for r in range(4) for c in range(4))])
        for i, stamp, m in rows:
            w.writerow([i, stamp, *(f"{x:.6f}" for x in np.asarray(m).reshape(-1))])


def visibility_stats(
    counts: NDArray[np.int64], objects: list[WorldObject], min_pixels: int = 100
) -> dict[str, dict[str, int | float]]:
    """Per target: frames where it is visible at all / with at least `min_pixels` pixels, and
    its largest and median visible area (pixels, over frames where it is visible)."""
    stats: dict[str, dict[str, int | float]] = {}
    for o in objects:
        if not o.is_target:
            continue
        c = counts[:, o.id]
        seen = c[c > 0]
        stats[o.name] = {
            "frames_visible": int((c > 0).sum()),
            f"frames_ge_{min_pixels}px": int((c >= min_pixels).sum()),
            "max_px": int(c.max()) if len(c) else 0,
            "median_px": float(np.median(seen)) if len(seen) else 0.0,
        }
    return stats
