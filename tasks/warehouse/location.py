"""Where a warehouse lives: a local folder, or an object-store URL plus a local state folder.

The data (tables, model weights, reports) may live at any fsspec URL (``s3://``, ``gs://``,
``memory://`` ...).  What has to be on this machine (Prefect's home, the writer lock, the DuckDB
catalog file, temporary files) lives in a state folder.  A local warehouse stays a plain
``Path`` that is its own state folder, so every local code path is unchanged.

Credentials and endpoints of a store come from fsspec's own configuration (its config files or
``FSSPEC_<PROTOCOL>_<OPTION>`` variables, e.g. ``FSSPEC_S3_ENDPOINT_URL``).

Single files under the root (calibrations, reports, run summaries) are a :data:`WarehouseFile`:
a Path for a local warehouse, the object's URL for a remote one; :func:`write_bytes_atomic`,
:func:`read_bytes` and :func:`file_exists` take either.
"""

from __future__ import annotations

import hashlib
import os
import uuid
from dataclasses import dataclass
from pathlib import Path

from fsspec import AbstractFileSystem
from fsspec.core import split_protocol, url_to_fs

DEFAULT_WAREHOUSE = "warehouse"
_LOCAL_PROTOCOLS = {"file", "local"}
#: Stores where one PUT of a whole object is atomic: readers see the old object or the new one.
ATOMIC_PUT_PROTOCOLS = {"s3", "s3a", "gs", "gcs", "az", "abfs", "abfss", "memory"}


@dataclass(frozen=True)
class RemoteWarehouse:
    """A warehouse whose data lives at ``url``; ``local`` holds this machine's state."""

    url: str
    local: Path

    @property
    def fs(self) -> AbstractFileSystem:
        # fsspec caches filesystem instances, so this is cheap and shares one client.
        return url_to_fs(self.url)[0]

    @property
    def root(self) -> str:
        """The warehouse root as a path inside ``fs`` (no protocol)."""
        return str(url_to_fs(self.url)[1]).rstrip("/")

    @property
    def protocol(self) -> str:
        return _protocol(self.fs)

    @property
    def atomic_put(self) -> bool:
        return self.protocol in ATOMIC_PUT_PROTOCOLS

    def path(self, *parts: str) -> str:
        """``parts`` joined under the root, as a path inside ``fs``."""
        return "/".join([self.root, *parts])

    def uri(self, *parts: str) -> str:
        """``parts`` joined under the root, with the protocol (what DuckDB is given)."""
        return str(self.fs.unstrip_protocol(self.path(*parts)))

    def put_bytes(self, path: str, data: bytes) -> None:
        """Write a whole object at ``path`` (inside ``fs``), never visible half-written."""
        _put_whole(self.fs, path, data)

    def __str__(self) -> str:
        return self.url


WarehouseRoot = Path | RemoteWarehouse
#: One file of a warehouse: a local Path, or the fsspec URL of an object in a remote one.
WarehouseFile = Path | str


def _protocol(fs: AbstractFileSystem) -> str:
    proto = fs.protocol
    return proto if isinstance(proto, str) else proto[0]


def _put_whole(fs: AbstractFileSystem, path: str, data: bytes) -> None:
    """One PUT where that is atomic, else a temporary name renamed into place, so readers
    never see a partial object."""
    if _protocol(fs) in ATOMIC_PUT_PROTOCOLS:
        fs.pipe_file(path, data)
        return
    parent, name = path.rsplit("/", 1)
    fs.makedirs(parent, exist_ok=True)
    tmp = f"{parent}/.{name}.{uuid.uuid4().hex}.tmp"
    try:
        fs.pipe_file(tmp, data)
        fs.mv(tmp, path)
    finally:
        if fs.exists(tmp):
            fs.rm_file(tmp)


def warehouse_file(root: WarehouseRoot, relpath: str) -> WarehouseFile:
    """``relpath`` (``/``-separated) below the root: a Path, or a URL for a remote root."""
    return root / relpath if isinstance(root, Path) else root.uri(relpath)


def write_bytes_atomic(target: WarehouseFile, data: bytes) -> None:
    """Write a whole file: locally a temporary file, fsynced and renamed into place (parents
    made as needed); at a URL one PUT (see :meth:`RemoteWarehouse.put_bytes`)."""
    if isinstance(target, Path):
        target.parent.mkdir(parents=True, exist_ok=True)
        tmp = target.with_name(f".{target.name}.{uuid.uuid4().hex}.tmp")
        try:
            with tmp.open("wb") as fh:
                fh.write(data)
                fh.flush()
                os.fsync(fh.fileno())
            os.replace(tmp, target)
        finally:
            tmp.unlink(missing_ok=True)
        return
    fs, path = url_to_fs(target)
    _put_whole(fs, path, data)


def read_bytes(target: WarehouseFile) -> bytes:
    """The whole file; FileNotFoundError when it is not there."""
    if isinstance(target, Path):
        return target.read_bytes()
    fs, path = url_to_fs(target)
    return bytes(fs.cat_file(path))


def file_exists(target: WarehouseFile) -> bool:
    if isinstance(target, Path):
        return target.is_file()
    fs, path = url_to_fs(target)
    fs.invalidate_cache(path)  # another process may have written it since it was listed
    return bool(fs.isfile(path))


def is_url(spec: str) -> bool:
    return split_protocol(spec)[0] is not None


def default_state_dir(url: str) -> Path:
    """``$XDG_CACHE_HOME/bridgenav/<hash of the URL>`` (default ``~/.cache``)."""
    cache = Path(os.environ.get("XDG_CACHE_HOME") or "~/.cache").expanduser()
    return cache / "bridgenav" / hashlib.sha256(url.encode()).hexdigest()[:16]


def open_warehouse(
    spec: str | Path | None = None, state_dir: str | Path | None = None
) -> WarehouseRoot:
    """``spec``, else $BRIDGENAV_WAREHOUSE, else ./warehouse.

    A path or ``file://`` URL gives the absolute local Path.  Any other URL gives a
    RemoteWarehouse whose state lives in ``state_dir``, else $BRIDGENAV_STATE, else
    :func:`default_state_dir`.  A local warehouse keeps its state inside itself.
    """
    raw = spec or os.environ.get("BRIDGENAV_WAREHOUSE") or DEFAULT_WAREHOUSE
    if isinstance(raw, Path) or not is_url(raw):
        return Path(raw).expanduser().resolve()
    protocol, inner = split_protocol(raw)
    if protocol in _LOCAL_PROTOCOLS:
        return Path(inner).expanduser().resolve()
    url = raw.rstrip("/")
    state = state_dir or os.environ.get("BRIDGENAV_STATE") or default_state_dir(url)
    return RemoteWarehouse(url, Path(state).expanduser().resolve())


def state_dir(root: WarehouseRoot) -> Path:
    """The machine-local folder of a warehouse: Prefect home, writer lock, DuckDB catalog,
    the demo world, training hand-off files."""
    return root if isinstance(root, Path) else root.local


def exists(root: WarehouseRoot) -> bool:
    return root.exists() if isinstance(root, Path) else bool(root.fs.exists(root.root))
