"""Wheel odometry: the true motion measured with scale errors, gyro bias and noise, integrated."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

F64 = NDArray[np.float64]


def _se2(x: float, y: float, yaw: float) -> F64:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, x], [s, c, y], [0, 0, 1.0]])


def wheel_odometry(
    true_poses: list[tuple[float, float, float]], dt: float, rng: np.random.Generator
) -> list[F64]:
    """odom_T_base_link (4x4) per sample; odom is the robot's start pose.

    Drift comes from a wheel-radius scale error (~1%), a wheel-base error that scales the
    measured rotation (~2%), a small yaw-rate bias, and per-step noise."""
    scale = 1.0 + rng.normal(0, 0.01)
    rot_scale = 1.0 + rng.normal(0, 0.02)
    bias = rng.normal(0, 0.002)
    est = np.eye(3)
    out = []
    prev = _se2(*true_poses[0])
    for x, y, yaw in true_poses:
        cur = _se2(x, y, yaw)
        step = np.linalg.inv(prev) @ cur
        prev = cur
        dist = float(step[0, 2])  # forward travel; a diff-drive base has no sideways motion
        dyaw = float(np.arctan2(step[1, 0], step[0, 0]))
        moving = abs(dist) > 1e-6 or abs(dyaw) > 1e-6
        noise = rng.normal(0, 0.0005, 2) if moving else np.zeros(2)
        dist = dist * scale + noise[0]
        dyaw = dyaw * rot_scale + (bias * dt if moving else 0.0) + noise[1]
        est = est @ _se2(dist * np.cos(dyaw / 2), dist * np.sin(dyaw / 2), dyaw)
        m = np.eye(4)
        m[:2, :2] = est[:2, :2]
        m[:2, 3] = est[:2, 2]
        out.append(m)
    return out
