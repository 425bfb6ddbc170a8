"""A 16-beam spinning LiDAR (360 deg, +-15 deg vertical) cast against the same scene."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from tasks.world.render import Renderer

F32 = NDArray[np.float32]
F64 = NDArray[np.float64]

MIN_RANGE_M = 0.3
MAX_RANGE_M = 30.0


def beam_directions(
    beams: int = 16, vertical_fov_deg: float = 30.0, azimuth_step_deg: float = 0.4
) -> F32:
    """Unit ray directions in the lidar frame (x forward, z up)."""
    elev = np.deg2rad(np.linspace(-vertical_fov_deg / 2, vertical_fov_deg / 2, beams))
    az = np.deg2rad(np.arange(0.0, 360.0, azimuth_step_deg))
    e, a = np.meshgrid(elev, az, indexing="ij")
    d = np.stack([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)], -1)
    return d.reshape(-1, 3).astype(np.float32)


def scan(
    renderer: Renderer,
    world_t_lidar: F64,
    dirs: F32,
    rng: np.random.Generator,
    range_noise_m: float = 0.005,
    dropout: float = 0.01,
) -> F32:
    """Points (lidar frame) of one sweep taken from a single pose, with range noise."""
    r = world_t_lidar[:3, :3].astype(np.float32)
    origins = np.broadcast_to(world_t_lidar[:3, 3].astype(np.float32), dirs.shape)
    t = renderer.cast(origins, dirs @ r.T)["t_hit"]
    rng_noise = rng.standard_normal(len(t), dtype=np.float32) * range_noise_m
    keep = np.isfinite(t) & (t > MIN_RANGE_M) & (t < MAX_RANGE_M) & (rng.random(len(t)) > dropout)
    ranges = t[keep] + rng_noise[keep]
    return np.asarray(dirs[keep] * ranges[:, None], dtype=np.float32)
