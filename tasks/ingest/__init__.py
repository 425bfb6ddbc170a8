"""Ingest robot logs (ROS1/ROS2/MCAP bags, 7-Scenes and TUM folders) into frames and scans."""

from tasks.ingest.api import LOG_KINDS, detect_log_kind, ingest_log
from tasks.ingest.models import IngestOptions, IngestReport, IngestResult, LogMeta
from tasks.logs.errors import IngestError

__all__ = [
    "LOG_KINDS",
    "IngestError",
    "IngestOptions",
    "IngestReport",
    "IngestResult",
    "LogMeta",
    "detect_log_kind",
    "ingest_log",
]
