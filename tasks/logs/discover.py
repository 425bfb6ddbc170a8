"""Find the robot logs in a folder: bags, MCAP files, ROS2 bag folders, frame folders."""

from __future__ import annotations

from pathlib import Path

from tasks.logs.manifest import LogEntry, read_manifest, resolve_logs

MANIFEST_NAME = "manifest.csv"


def _is_log(path: Path) -> bool:
    if path.is_file():
        return path.suffix in {".bag", ".mcap", ".db3"} and not (
            path.suffix == ".db3" and (path.parent / "metadata.yaml").exists()
        )
    return (
        (path / "metadata.yaml").is_file()
        or any(path.glob("frame-*.color.*"))
        or (path / "rgb.txt").is_file()
    )


def discover_logs(
    folder: Path, robot_id: str | None = None, env_id: str | None = None
) -> list[LogEntry]:
    """Logs in ``folder`` (not recursing into a log): ``manifest.csv`` there names their ids;
    logs it does not list get the given or default ids."""
    if not folder.is_dir():
        raise FileNotFoundError(f"log folder {folder} does not exist")
    manifest = folder / MANIFEST_NAME
    listed = read_manifest(manifest) if manifest.is_file() else []
    known = {e.path.resolve() for e in listed}
    found: list[Path] = []
    stack = [folder]
    while stack:
        d = stack.pop()
        for child in sorted(d.iterdir()):
            if child.name.startswith("."):
                continue
            if _is_log(child):
                found.append(child)
            elif child.is_dir():
                stack.append(child)
    others = [p for p in sorted(found) if p.resolve() not in known]
    return listed + resolve_logs(others, None, robot_id, env_id)
