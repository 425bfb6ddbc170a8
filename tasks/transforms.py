"""Rigid transforms: 4x4 matrices <-> (x, y, z, qx, qy, qz, qw), interpolation, alignment."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

F64 = NDArray[np.float64]


def quat_to_matrix(qx: float, qy: float, qz: float, qw: float) -> F64:
    q = np.array([qw, qx, qy, qz], dtype=np.float64)
    n = np.linalg.norm(q)
    if n == 0:
        raise ValueError("zero quaternion")
    w, x, y, z = q / n
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def matrix_to_quat(r: F64) -> tuple[float, float, float, float]:
    """Rotation matrix -> (qx, qy, qz, qw) with qw >= 0 (Shepperd's method)."""
    m = np.asarray(r, dtype=np.float64)
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0:
        s = 2.0 * np.sqrt(tr + 1.0)
        w, x = 0.25 * s, (m[2, 1] - m[1, 2]) / s
        y, z = (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * np.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        w, x = (m[2, 1] - m[1, 2]) / s, 0.25 * s
        y, z = (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * np.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        w, x = (m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s
        y, z = 0.25 * s, (m[1, 2] + m[2, 1]) / s
    else:
        s = 2.0 * np.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        w, x = (m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s
        y, z = (m[1, 2] + m[2, 1]) / s, 0.25 * s
    q = np.array([x, y, z, w])
    q /= np.linalg.norm(q)
    if q[3] < 0:
        q = -q
    return float(q[0]), float(q[1]), float(q[2]), float(q[3])


def pose7_to_matrix(p: tuple[float, ...] | list[float] | F64) -> F64:
    x, y, z, qx, qy, qz, qw = (float(v) for v in p)
    t = np.eye(4)
    t[:3, :3] = quat_to_matrix(qx, qy, qz, qw)
    t[:3, 3] = (x, y, z)
    return t


def matrix_to_pose7(t: F64) -> tuple[float, float, float, float, float, float, float]:
    qx, qy, qz, qw = matrix_to_quat(t[:3, :3])
    return float(t[0, 3]), float(t[1, 3]), float(t[2, 3]), qx, qy, qz, qw


def slerp(q0: F64, q1: F64, u: float) -> F64:
    """Spherical interpolation of unit quaternions (x, y, z, w order)."""
    d = float(np.dot(q0, q1))
    if d < 0:
        q1, d = -q1, -d
    if d > 0.9995:
        q = q0 + u * (q1 - q0)
        return np.asarray(q / np.linalg.norm(q), dtype=np.float64)
    th = np.arccos(d)
    out = (np.sin((1 - u) * th) * q0 + np.sin(u * th) * q1) / np.sin(th)
    return np.asarray(out, dtype=np.float64)


def interpolate_pose(t0: F64, t1: F64, u: float) -> F64:
    """Pose at fraction ``u`` between two poses: linear translation, slerped rotation."""
    q0 = np.array(matrix_to_quat(t0[:3, :3]))
    q1 = np.array(matrix_to_quat(t1[:3, :3]))
    q = slerp(q0, q1, u)
    out = np.eye(4)
    out[:3, :3] = quat_to_matrix(*q)
    out[:3, 3] = (1 - u) * t0[:3, 3] + u * t1[:3, 3]
    return out


def umeyama_se3(src: F64, dst: F64) -> F64:
    """Least-squares rigid transform (no scale) mapping points ``src`` onto ``dst`` (both Nx3)."""
    mu_s, mu_d = src.mean(0), dst.mean(0)
    cov = (dst - mu_d).T @ (src - mu_s) / len(src)
    u, _, vt = np.linalg.svd(cov)
    s = np.eye(3)
    if np.linalg.det(u) * np.linalg.det(vt) < 0:
        s[2, 2] = -1
    r = u @ s @ vt
    out = np.eye(4)
    out[:3, :3] = r
    out[:3, 3] = mu_d - r @ mu_s
    return out


def ate_rmse(estimated: F64, reference: F64) -> float:
    """Absolute trajectory error: RMSE of camera positions after SE(3) alignment (Nx4x4 each)."""
    est = np.asarray(estimated)[:, :3, 3]
    ref = np.asarray(reference)[:, :3, 3]
    if len(est) != len(ref) or len(est) < 3:
        raise ValueError(
            f"ATE needs two equal trajectories of >= 3 poses, got {len(est)}/{len(ref)}"
        )
    a = umeyama_se3(est, ref)
    aligned = est @ a[:3, :3].T + a[:3, 3]
    return float(np.sqrt(np.mean(np.sum((aligned - ref) ** 2, axis=1))))
