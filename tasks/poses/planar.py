"""Ground robots drive on one floor: put an estimated trajectory back onto its plane of motion.

A scan matcher estimates six degrees of freedom, so a wheeled robot's trajectory comes out with
small spurious roll and pitch (on the demo world a median rotation error of 0.8 deg, which moves
a surface 2 m away by about 2 cm, a whole map voxel). When a rigidly mounted camera moves in a
plane, every pose relative to the first is a rotation about one axis (the floor normal, in the
first camera's frame) and a translation perpendicular to it. Snapping keeps each pose's
rotation about that axis (its yaw) and its in-plane translation, and drops the rest.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

F64 = NDArray[np.float64]

#: Relative rotations smaller than this carry too little of the axis to estimate it from.
MIN_AXIS_ROTATION_RAD = np.deg2rad(5.0)


@dataclass(frozen=True)
class PlanarFit:
    """How far a trajectory is from planar motion about ``normal`` (first camera's frame)."""

    normal: tuple[float, float, float]
    normal_source: str  # "odometry frame" | "rotation axes" | "translation plane"
    max_offset_m: float  # largest distance of a camera position from the plane of motion
    tilt_p95_deg: float  # 95th percentile of the rotation each pose loses when snapped


def rotation_vector(r: F64) -> F64:
    """Axis times angle (radians) of a rotation matrix."""
    cos = np.clip((np.trace(r) - 1.0) / 2.0, -1.0, 1.0)
    angle = float(np.arccos(cos))
    axis = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
    norm = float(np.linalg.norm(axis))
    if norm < 1e-12:
        if angle < 1e-6:
            return np.zeros(3)
        # 180 deg: the axis is the eigenvector of eigenvalue 1
        w, v = np.linalg.eigh((r + r.T) / 2.0)
        return np.asarray(v[:, int(np.argmax(w))] * angle, dtype=np.float64)
    return axis / norm * angle


def axis_rotation(axis: F64, angle: float) -> F64:
    """Rotation matrix of ``angle`` radians about the unit vector ``axis`` (Rodrigues)."""
    k = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    return np.asarray(np.eye(3) + np.sin(angle) * k + (1.0 - np.cos(angle)) * (k @ k),
                      dtype=np.float64)


def motion_normal(relative: F64) -> tuple[F64, str] | None:
    """The common rotation axis of poses relative to the first (Nx4x4), else the normal of the
    plane their positions span; None when the motion shows neither (too little of it)."""
    vectors = np.array([rotation_vector(t[:3, :3]) for t in relative])
    turned = vectors[np.linalg.norm(vectors, axis=1) > MIN_AXIS_ROTATION_RAD]
    if len(turned) >= 3:
        n = np.linalg.svd(turned, full_matrices=False)[2][0]
        return n / np.linalg.norm(n), "rotation axes"
    positions = relative[:, :3, 3] - relative[:, :3, 3].mean(axis=0)
    if len(positions) < 3:
        return None
    _, spread, vt = np.linalg.svd(positions, full_matrices=False)
    if spread[1] < 1e-3 * max(float(spread[0]), 1e-12) or spread[1] < 1e-6:
        return None  # a straight line (or standing still) does not fix a plane
    return vt[2] / np.linalg.norm(vt[2]), "translation plane"


def _yaw_about(r: F64, n: F64) -> float:
    """Signed angle by which ``r`` turns vectors perpendicular to ``n`` about ``n``."""
    helper = np.eye(3)[int(np.argmin(np.abs(n)))]
    u = np.cross(n, helper)
    u /= np.linalg.norm(u)
    w = r @ u
    w = w - (w @ n) * n
    return float(np.arctan2(n @ np.cross(u, w), u @ w))


def snap_to_plane(
    world_t_camera: F64, up_world: F64 | None = None
) -> tuple[F64, PlanarFit] | None:
    """Camera poses (Nx4x4, world frame) moved onto planar motion, and how far they were from it.

    ``up_world``: the floor normal in the world frame when it is known (an odometry frame's z
    axis); else it is estimated from the motion. None when the motion does not fix a plane."""
    first = world_t_camera[0]
    relative = np.linalg.inv(first) @ world_t_camera
    if up_world is not None:
        up = np.asarray(up_world, dtype=np.float64)
        n, source = first[:3, :3].T @ (up / np.linalg.norm(up)), "odometry frame"
    else:
        found = motion_normal(relative)
        if found is None:
            return None
        n, source = found
    snapped = np.tile(np.eye(4), (len(relative), 1, 1))
    tilts = np.empty(len(relative))
    for i, t in enumerate(relative):
        r = axis_rotation(n, _yaw_about(t[:3, :3], n))
        snapped[i, :3, :3] = r
        snapped[i, :3, 3] = t[:3, 3] - (t[:3, 3] @ n) * n
        tilts[i] = np.linalg.norm(rotation_vector(t[:3, :3] @ r.T))
    offsets = np.abs(relative[:, :3, 3] @ n)
    fit = PlanarFit(
        normal=(float(n[0]), float(n[1]), float(n[2])),
        normal_source=source,
        max_offset_m=float(offsets.max()),
        tilt_p95_deg=float(np.degrees(np.percentile(tilts, 95))),
    )
    return first @ snapped, fit
