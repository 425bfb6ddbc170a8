"""Poses the log already has (odometry, TF or dataset poses), with short gaps interpolated."""

from __future__ import annotations

import numpy as np
import pyarrow as pa
from numpy.typing import NDArray

from tasks.poses.config import PoseError
from tasks.poses.frames_io import frame_stamps_s, log_name
from tasks.transforms import interpolate_pose, pose7_to_matrix

F64 = NDArray[np.float64]


def odometry_gap_problem(frames: pa.Table, max_gap_s: float) -> str | None:
    """Why the odom poses cannot give every frame a pose, or None when they can."""
    have = np.asarray(frames.column("odom_pose").is_valid().to_numpy(zero_copy_only=False))
    if have.all():
        return None
    if not have.any():
        return "no frame has an odom_pose"
    known = np.flatnonzero(have)
    if not have[0] or not have[-1]:
        return (f"frames before index {known[0]} or after {known[-1]} have no odom_pose "
                "to interpolate from")
    stamps = frame_stamps_s(frames)
    gaps = np.diff(stamps[known])[np.diff(known) > 1]
    if gaps.size and gaps.max() > max_gap_s:
        return f"an odom_pose gap of {gaps.max():.3f} s exceeds odom_max_gap_s={max_gap_s}"
    return None


def odometry_poses(frames: pa.Table, max_gap_s: float) -> tuple[F64, list[str], int]:
    """(world-to-camera poses Nx4x4, source per frame, number of interpolated frames)."""
    problem = odometry_gap_problem(frames, max_gap_s)
    if problem is not None:
        raise PoseError(f"log {log_name(frames)}: method 'odometry': {problem}")
    pose7 = frames.column("odom_pose").to_pylist()
    sources = frames.column("odom_source").to_pylist()
    stamps = frame_stamps_s(frames)
    known = [i for i, p in enumerate(pose7) if p is not None]
    mats = {i: pose7_to_matrix(pose7[i]) for i in known}
    out = np.empty((len(pose7), 4, 4))
    src: list[str] = []
    nxt = np.searchsorted(known, np.arange(len(pose7)))
    for i in range(len(pose7)):
        if i in mats:
            out[i] = mats[i]
            src.append(sources[i] or "odometry")
            continue
        a, b = known[nxt[i] - 1], known[nxt[i]]
        u = (stamps[i] - stamps[a]) / (stamps[b] - stamps[a]) if stamps[b] > stamps[a] else 0.5
        out[i] = interpolate_pose(mats[a], mats[b], float(u))
        src.append(sources[a] or "odometry")
    return out, src, len(pose7) - len(known)
