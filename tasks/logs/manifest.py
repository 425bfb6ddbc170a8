"""Which robot and environment each log belongs to: from flags or a CSV manifest."""

from __future__ import annotations

import csv
import re
from dataclasses import dataclass
from pathlib import Path

DEFAULT_ROBOT = "robot0"
DEFAULT_ENV = "home0"
_ID = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*$")


class ManifestError(ValueError):
    pass


@dataclass(frozen=True)
class LogEntry:
    path: Path
    robot_id: str
    env_id: str
    log_id: str


def log_id_for(path: Path) -> str:
    """A log's default id: its file or folder name without the extension."""
    name = path.name
    for suffix in (".bag", ".mcap", ".db3"):
        if name.endswith(suffix):
            name = name[: -len(suffix)]
    return re.sub(r"[^A-Za-z0-9._-]", "_", name) or "log"


def _check_id(kind: str, value: str, where: str) -> str:
    if not _ID.match(value):
        raise ManifestError(f"{where}: {kind} {value!r} must be letters, digits, '.', '_' or '-'")
    return value


def read_manifest(path: Path) -> list[LogEntry]:
    """CSV with header path,robot_id,env_id[,log_id]; relative paths are relative to the CSV."""
    if not path.is_file():
        raise ManifestError(f"manifest {path} does not exist")
    with path.open(newline="") as fh:
        reader = csv.DictReader(fh)
        missing = {"path", "robot_id", "env_id"} - set(reader.fieldnames or [])
        if missing:
            raise ManifestError(f"manifest {path}: missing columns {sorted(missing)}")
        entries = []
        for line, row in enumerate(reader, start=2):
            where = f"{path}:{line}"
            log = Path(row["path"])
            log = log if log.is_absolute() else (path.parent / log)
            entries.append(
                LogEntry(
                    path=log,
                    robot_id=_check_id("robot_id", row["robot_id"].strip(), where),
                    env_id=_check_id("env_id", row["env_id"].strip(), where),
                    log_id=_check_id(
                        "log_id", (row.get("log_id") or "").strip() or log_id_for(log), where
                    ),
                )
            )
    return entries


def resolve_logs(
    logs: list[Path], manifest: Path | None, robot_id: str | None, env_id: str | None
) -> list[LogEntry]:
    """Logs from the command line get the flags' ids; a manifest adds its own rows."""
    entries = [
        LogEntry(
            path=p,
            robot_id=_check_id("robot_id", robot_id or DEFAULT_ROBOT, "--robot-id"),
            env_id=_check_id("env_id", env_id or DEFAULT_ENV, "--env-id"),
            log_id=log_id_for(p),
        )
        for p in logs
    ]
    if manifest is not None:
        entries += read_manifest(manifest)
    for e in entries:
        if not e.path.exists():
            raise ManifestError(f"log {e.path} does not exist")
    seen: dict[tuple[str, str], Path] = {}
    for e in entries:
        other = seen.setdefault((e.env_id, e.log_id), e.path)
        if other != e.path:
            raise ManifestError(
                f"logs {other} and {e.path} would both be log_id {e.log_id!r} in {e.env_id}; "
                "give one a log_id in a manifest"
            )
    return entries
