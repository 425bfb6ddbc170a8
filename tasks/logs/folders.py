"""Frame folders: the 7-Scenes layout and the TUM RGB-D layout, listed with stamps and poses."""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from decimal import Decimal, InvalidOperation
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from tasks.logs.errors import IngestError
from tasks.transforms import matrix_to_pose7

Pose7 = tuple[float, float, float, float, float, float, float]
Pinhole = tuple[float, float, float, float]  # fx, fy, cx, cy

SEVENSCENES_HZ = 30
SEVENSCENES_INTRINSICS: Pinhole = (585.0, 585.0, 320.0, 240.0)
TUM_FREIBURG1_INTRINSICS: Pinhole = (517.3, 516.5, 318.6, 255.3)
TUM_DEPTH_PER_METRE = 5000.0
MM_PER_METRE = 1000.0
_SEVENSCENES_COLOR = re.compile(r"frame-(\d+)\.color\.(jpg|jpeg|png)$")


@dataclass(frozen=True)
class FolderListing:
    kind: str  # '7scenes' | 'tum'
    rgb: list[tuple[int, Path]]  # (stamp ns, file), sorted by stamp
    depth: list[tuple[int, Path]]
    frame_numbers: list[int]  # frame_idx of each rgb entry
    intrinsics: Pinhole
    depth_per_metre: float
    poses: list[tuple[int, Pose7]] = field(default_factory=list)  # camera in world


def sevenscenes_stamp_ns(index: int, start_ns: int = 0) -> int:
    return start_ns + index * 1_000_000_000 // SEVENSCENES_HZ


def is_sevenscenes(path: Path) -> bool:
    return path.is_dir() and any(_SEVENSCENES_COLOR.match(p.name) for p in path.iterdir())


def is_tum(path: Path) -> bool:
    return path.is_dir() and (path / "rgb.txt").is_file() and (path / "depth.txt").is_file()


def _matrix_file(path: Path, shape: tuple[int, int]) -> NDArray[np.float64] | None:
    try:
        m = np.loadtxt(path, dtype=np.float64)
    except (OSError, ValueError) as exc:
        raise IngestError(f"cannot read {path}: {exc}") from exc
    if m.shape != shape:
        raise IngestError(f"{path} holds a {m.shape} matrix, expected {shape}")
    return m if np.isfinite(m).all() else None


def list_sevenscenes(path: Path) -> FolderListing:
    numbers = sorted(int(m.group(1)) for p in path.iterdir()
                     if (m := _SEVENSCENES_COLOR.match(p.name)))
    rgb, depth, poses = [], [], []
    for n in numbers:
        stem = path / f"frame-{n:06d}"
        color = next(p for ext in ("jpg", "jpeg", "png")
                     if (p := stem.with_name(f"{stem.name}.color.{ext}")).exists())
        depth_file = stem.with_name(f"{stem.name}.depth.png")
        if not depth_file.exists():
            raise IngestError(f"{color} has no depth image {depth_file.name} in {path}")
        stamp = sevenscenes_stamp_ns(n)
        rgb.append((stamp, color))
        depth.append((stamp, depth_file))
        pose_file = stem.with_name(f"{stem.name}.pose.txt")
        if pose_file.exists() and (pose := _matrix_file(pose_file, (4, 4))) is not None:
            poses.append((stamp, matrix_to_pose7(pose)))
    intrinsics = SEVENSCENES_INTRINSICS
    if (path / "camera-intrinsics.txt").exists():
        k = _matrix_file(path / "camera-intrinsics.txt", (3, 3))
        if k is None:
            raise IngestError(f"{path / 'camera-intrinsics.txt'} has non-finite entries")
        intrinsics = (float(k[0, 0]), float(k[1, 1]), float(k[0, 2]), float(k[1, 2]))
    return FolderListing("7scenes", rgb, depth, numbers, intrinsics, MM_PER_METRE, poses)


def seconds_to_ns(text: str) -> int:
    """Exact for TUM's decimal seconds (a float would lose the microseconds)."""
    return int(Decimal(text) * 1_000_000_000)


def _tum_lines(path: Path) -> list[list[str]]:
    if not path.exists():
        return []
    return [line.split() for line in path.read_text().splitlines()
            if line.strip() and not line.lstrip().startswith("#")]


def _tum_files(root: Path, name: str) -> list[tuple[int, Path]]:
    out = []
    for i, parts in enumerate(_tum_lines(root / name)):
        try:
            out.append((seconds_to_ns(parts[0]), root / parts[1]))
        except (IndexError, InvalidOperation) as exc:
            raise IngestError(f"{root / name} line {i + 1}: expected 'timestamp filename'") from exc
    return sorted(out)


def camera_json_intrinsics(path: Path) -> Pinhole:
    """Open3D's camera json (column-major ``intrinsic_matrix``) or plain fx/fy/cx/cy keys."""
    try:
        spec = json.loads(path.read_text())
        if "intrinsic_matrix" in spec:
            k = np.asarray(spec["intrinsic_matrix"], dtype=np.float64).reshape(3, 3).T
            return float(k[0, 0]), float(k[1, 1]), float(k[0, 2]), float(k[1, 2])
        return float(spec["fx"]), float(spec["fy"]), float(spec["cx"]), float(spec["cy"])
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise IngestError(f"cannot read intrinsics from {path}: {exc}") from exc


def list_tum(path: Path) -> FolderListing:
    rgb, depth = _tum_files(path, "rgb.txt"), _tum_files(path, "depth.txt")
    poses = []
    for i, parts in enumerate(_tum_lines(path / "groundtruth.txt")):
        try:
            values = tuple(float(v) for v in parts[1:8])
            if len(values) != 7:
                raise ValueError(f"{len(values)} pose values")
            poses.append((seconds_to_ns(parts[0]), values))
        except (ValueError, InvalidOperation) as exc:
            raise IngestError(f"{path / 'groundtruth.txt'} line {i + 1}: expected "
                              "'timestamp tx ty tz qx qy qz qw'") from exc
    camera = path / "camera.json"
    intrinsics = camera_json_intrinsics(camera) if camera.exists() else TUM_FREIBURG1_INTRINSICS
    return FolderListing("tum", rgb, depth, list(range(len(rgb))), intrinsics,
                         TUM_DEPTH_PER_METRE, sorted(poses))  # type: ignore[arg-type]
