"""Entry points: which kind of log a path is, and ingesting it into frames and scans tables."""

from __future__ import annotations

import time
from pathlib import Path

from tasks.ingest.folder import ingest_folder
from tasks.ingest.models import IngestOptions, IngestReport, IngestResult, LogMeta
from tasks.ingest.rosbag import ingest_bag
from tasks.ingest.tables import frames_table, scans_table
from tasks.logs.errors import IngestError
from tasks.logs.folders import is_sevenscenes, is_tum

ROS1_MAGIC = b"#ROSBAG V2.0"
MCAP_MAGIC = b"\x89MCAP"
SQLITE_MAGIC = b"SQLite format 3\x00"
LOG_KINDS = ("ros1", "ros2", "mcap", "7scenes", "tum")


def _file_kind(path: Path) -> str | None:
    with path.open("rb") as f:
        head = f.read(16)
    if head.startswith(ROS1_MAGIC):
        return "ros1"
    if head.startswith(MCAP_MAGIC):
        return "mcap"
    if head.startswith(SQLITE_MAGIC):
        return "ros2"
    return {".bag": "ros1", ".db3": "ros2", ".mcap": "mcap"}.get(path.suffix)


def _metadata_kind(path: Path) -> str:
    text = (path / "metadata.yaml").read_text(errors="replace")
    if "storage_identifier: mcap" in text:
        return "mcap"
    if "storage_identifier: sqlite3" in text:
        return "ros2"
    raise IngestError(f"{path / 'metadata.yaml'}: unknown storage_identifier")


def detect_log_kind(path: Path) -> str:
    """'ros1' (.bag), 'ros2' (.db3 or a bag folder with metadata.yaml), 'mcap', '7scenes', 'tum'."""
    path = Path(path)
    if not path.exists():
        raise IngestError(f"log {path} does not exist")
    if path.is_file():
        kind = _file_kind(path)
        if kind is None:
            raise IngestError(f"{path} is not a ROS1 .bag, ROS2 .db3 or .mcap file")
        return kind
    if (path / "metadata.yaml").exists():
        return _metadata_kind(path)
    if is_tum(path):
        return "tum"
    if is_sevenscenes(path):
        return "7scenes"
    raise IngestError(
        f"{path} is not a log: no metadata.yaml (ROS2 bag), rgb.txt + depth.txt (TUM) or "
        "frame-N.color.jpg files (7-Scenes)"
    )


def ingest_log(
    path: Path, meta: LogMeta, options: IngestOptions, fingerprint: str, progress: bool = False
) -> IngestResult:
    start = time.perf_counter()
    path = Path(path)
    kind = detect_log_kind(path)
    if kind in ("7scenes", "tum"):
        got = ingest_folder(path, kind, options, progress)
    else:
        got = ingest_bag(path, kind, options, progress)
    if not got.rows:
        raise IngestError(f"no frames could be built from {path}; skipped: {got.skipped}")
    frames = frames_table(got.rows, meta, fingerprint)
    scans = scans_table(got.scans, meta, fingerprint)
    report = IngestReport(
        log_kind=kind, topics=got.topics, n_rgb=got.n_rgb, n_frames=frames.num_rows,
        n_scans=scans.num_rows, skipped=got.skipped, pose_source=got.pose_source,
        wall_s=time.perf_counter() - start,
    )
    return IngestResult(frames, scans, report)
