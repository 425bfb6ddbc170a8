"""Content fingerprints: what a stage's output depends on, hashed so caches key on content."""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Iterable, Mapping
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

PACKAGE_VERSION = "0.1.0"
_ROOTS = [Path(__file__).resolve().parents[2] / d for d in ("tasks", "flows", "schemas")]


def _canonical(obj: Any) -> Any:
    if isinstance(obj, Mapping):
        return {str(k): _canonical(v) for k, v in sorted(obj.items(), key=lambda kv: str(kv[0]))}
    if isinstance(obj, (list, tuple)):
        return [_canonical(v) for v in obj]
    if isinstance(obj, Path):
        return str(obj)
    if isinstance(obj, np.generic):
        return obj.item()
    return obj


def fingerprint_json(obj: Any) -> str:
    """sha256 of the canonical JSON form of ``obj`` (dict keys sorted)."""
    blob = json.dumps(_canonical(obj), sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(blob.encode()).hexdigest()


def fingerprint_bytes(data: bytes | memoryview) -> str:
    return hashlib.sha256(data).hexdigest()


class HashMemo:
    """sha256 of files already hashed, keyed on what the kernel says about them (size, inode,
    mtime and ctime in ns: any write changes ctime, which no user can set back), kept in a
    JSON file of this machine's state folder.  A re-run then re-reads no unchanged log."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.dirty = False
        try:
            self.entries: dict[str, list[Any]] = json.loads(path.read_text())
        except (OSError, ValueError):
            self.entries = {}

    @staticmethod
    def _stamp(path: Path) -> list[int]:
        st = path.stat()
        return [st.st_size, st.st_ino, st.st_mtime_ns, st.st_ctime_ns]

    def get(self, path: Path) -> str | None:
        entry = self.entries.get(str(path.resolve()))
        return str(entry[1]) if entry and entry[0] == self._stamp(path) else None

    def put(self, path: Path, digest: str) -> None:
        self.entries[str(path.resolve())] = [self._stamp(path), digest]
        self.dirty = True

    def save(self) -> None:
        if not self.dirty:
            return
        tmp = self.path.with_name(f".{self.path.name}.{os.getpid()}.tmp")
        tmp.write_text(json.dumps(self.entries))
        os.replace(tmp, self.path)
        self.dirty = False


_MEMO: HashMemo | None = None


def use_hash_memo(path: Path | None) -> None:
    """Remember file hashes in ``path`` (None: hash every time)."""
    global _MEMO
    _MEMO = HashMemo(path) if path is not None else None


def _sha256_file(path: Path, chunk: int = 1 << 22) -> str:
    h = hashlib.sha256()
    with path.open("rb") as fh:
        while block := fh.read(chunk):
            h.update(block)
    return h.hexdigest()


def _remembered_sha256(path: Path) -> str:
    memo = _MEMO
    if memo is None:
        return _sha256_file(path)
    digest = memo.get(path)
    if digest is None:
        digest = _sha256_file(path)
        memo.put(path, digest)
    return digest


def fingerprint_file(path: Path) -> str:
    """sha256 of a file's bytes (paths and mtimes are deliberately not part of it)."""
    digest = _remembered_sha256(path)
    if _MEMO is not None:
        _MEMO.save()
    return digest


def fingerprint_paths(paths: Iterable[Path]) -> str:
    """Fingerprint of a set of files or folders: their relative names and contents."""
    items: list[tuple[str, str]] = []
    for root in paths:
        files = sorted(p for p in root.rglob("*") if p.is_file()) if root.is_dir() else [root]
        for f in files:
            rel = f.relative_to(root).as_posix() if root.is_dir() else f.name
            items.append((rel, _remembered_sha256(f)))
    if _MEMO is not None:
        _MEMO.save()
    return fingerprint_json(items)


@lru_cache(maxsize=64)
def source_fingerprint(*modules: str) -> str:
    """Hash of the Python sources under the given package paths (e.g. ``tasks/ingest``).

    Stage caches include it, so editing a stage's code invalidates that stage only.
    """
    items: list[tuple[str, str]] = []
    base = _ROOTS[0].parent
    for mod in modules:
        root = base / mod
        files = sorted(root.rglob("*.py")) if root.is_dir() else [root.with_suffix(".py")]
        for f in files:
            if f.is_file():
                items.append((f.relative_to(base).as_posix(), _sha256_file(f)))
    return fingerprint_json(items)[:16]


@lru_cache(maxsize=1)
def code_version() -> str:
    """Package version plus a hash of all project sources: identical code, identical version."""
    return f"{PACKAGE_VERSION}+src.{source_fingerprint('tasks', 'flows', 'schemas')}"
