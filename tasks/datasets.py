"""The data a training or evaluation run uses: a map, its crops, photos and links."""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import pyarrow as pa
import pyarrow.compute as pc

from schemas.tables import get_spec
from tasks.frame_codec import DecodedImages
from tasks.warehouse.location import WarehouseRoot
from tasks.warehouse.store import read_table, table_files

MAP_STAGES = ("map", "import_crops")
_PHOTO_BYTES = ("image_jpeg", "original")


class DataError(ValueError):
    pass


def joined_fingerprints(table: pa.Table) -> str:
    """The distinct partition fingerprints behind some rows: changes when any of them does."""
    return ",".join(sorted(set(table["fingerprint"].to_pylist())))


def linked_photos_fingerprint(root: WarehouseRoot, env_id: str, map_version: str) -> str:
    """EnvData.fingerprints()["photos"] without reading the images."""
    links = read_table(
        root,
        "photo_links",
        filters=[("env_id", "=", env_id), ("map_version", "=", map_version)],
        columns=["object_name"],
    )
    photos = read_table(
        root, "photos", filters=[("env_id", "=", env_id)], columns=["object_name", "fingerprint"]
    )
    linked = photos.filter(pc.is_in(photos["object_name"], links["object_name"]))
    return joined_fingerprints(linked)


def current_map_version(root: WarehouseRoot, env_id: str, deblur: str = "none") -> str:
    """The newest map (built or imported) of the environment under this deblur option.  Each
    stage of a nightly run asks; the answer is kept while stage_runs' files are unchanged."""
    state = _files_state(root, ("stage_runs",))
    key = (str(root), env_id, deblur, state)
    if state is not None and key in _MAP_VERSIONS:
        return _MAP_VERSIONS[key]
    version = _newest_map_version(root, env_id, deblur)
    if state is not None:
        _MAP_VERSIONS.clear()
        _MAP_VERSIONS[key] = version
    return version


_MAP_VERSIONS: dict[tuple[object, ...], str] = {}


def _newest_map_version(root: WarehouseRoot, env_id: str, deblur: str) -> str:
    runs = read_table(
        root,
        "stage_runs",
        filters=[("env_id", "=", env_id), ("stage", "in", list(MAP_STAGES))],
        columns=["status", "params_json", "partition_json", "finished_ns"],
    )
    best: tuple[int, str] | None = None
    for r in runs.to_pylist():
        if r["status"] == "failed":
            continue
        if json.loads(r["params_json"]).get("deblur", "none") != deblur:
            continue
        version = json.loads(r["partition_json"]).get("map_version")
        if version and (best is None or r["finished_ns"] > best[0]):
            best = (r["finished_ns"], version)
    if best is None:
        raise DataError(
            f"environment {env_id!r} has no map with deblur={deblur!r}; "
            "run `bridgenav run` or `bridgenav import-crops` first"
        )
    return best[1]


@dataclass(frozen=True)
class EnvData:
    root: WarehouseRoot
    env_id: str
    map_version: str
    deblur: str
    crops: pa.Table  # crop_id, instance_id, jpeg, fingerprint, ...
    photos: pa.Table  # photos of linked objects only, without image bytes (see photo_jpegs)
    links: dict[str, int]  # object name -> instance id
    link_source: str

    def fingerprints(self) -> dict[str, str]:
        return {
            "crops": joined_fingerprints(self.crops),
            "photos": joined_fingerprints(self.photos),
            "links": json.dumps(self.links, sort_keys=True),
        }

    def crop_images(self) -> DecodedImages:
        return DecodedImages(self.crops["jpeg"].to_pylist())

    def photo_split(self, split: str, shots: int | None = None) -> pa.Table:
        """Photos of one split; with ``shots`` the first n per object in file-name order."""
        t = self.photos.filter(pc.equal(self.photos["split"], split)).sort_by(
            [("object_name", "ascending"), ("source_path", "ascending")]
        )
        if shots is None:
            return t
        keep: list[int] = []
        count: dict[str, int] = {}
        for i, name in enumerate(t["object_name"].to_pylist()):
            count[name] = count.get(name, 0) + 1
            if count[name] <= shots:
                keep.append(i)
        return t.take(pa.array(keep, pa.int64()))

    def photo_jpegs(self, photo_ids: list[str]) -> list[bytes]:
        """The upright JPEGs of some photos, in the order asked.  ``photos`` holds no image
        bytes (hundreds of MB for a home's phone photos): only the stages that compute read
        them."""
        if not photo_ids:
            return []
        wanted = pc.is_in(self.photos["photo_id"], pa.array(photo_ids, pa.string()))
        names = sorted(set(self.photos.filter(wanted)["object_name"].to_pylist()))
        t = read_table(
            self.root,
            "photos",
            filters=[
                ("env_id", "=", self.env_id),
                ("object_name", "in", names),  # prunes the other objects' partitions
                ("photo_id", "in", sorted(set(photo_ids))),
            ],
            columns=["photo_id", "image_jpeg"],
        )
        found = dict(zip(t["photo_id"].to_pylist(), t["image_jpeg"].to_pylist(), strict=True))
        missing = [i for i in photo_ids if i not in found]
        if missing:
            raise DataError(f"photos {missing[:3]} of {self.env_id!r} are no longer stored")
        return [found[i] for i in photo_ids]


_RECENT: dict[tuple[object, ...], EnvData] = {}


def _files_state(root: WarehouseRoot, tables: tuple[str, ...]) -> tuple[object, ...] | None:
    """Names, sizes and mtimes of a local warehouse's part files of some tables: any write
    changes them (files are replaced, never edited). None for a remote root."""
    if not isinstance(root, Path):
        return None
    state: list[object] = []
    for table in tables:
        for f in table_files(root, table):
            st = os.stat(f)
            state.append((f, st.st_size, st.st_mtime_ns))
    return tuple(state)


def load_env_data(
    root: WarehouseRoot, env_id: str, deblur: str = "none", map_version: str | None = None
) -> EnvData:
    """The environment's data for training, embedding, evaluation and locate.  The stages of one
    nightly run each ask for it; the last one read is kept while its files are unchanged."""
    version = map_version or current_map_version(root, env_id, deblur)
    state = _files_state(root, ("crops", "photo_links", "photos"))
    key = (str(root), env_id, deblur, version, state)
    if state is not None and key in _RECENT:
        return _RECENT[key]
    data = _read_env_data(root, env_id, deblur, version)
    _RECENT.clear()
    if state is not None:
        _RECENT[key] = data
    return data


def _read_env_data(root: WarehouseRoot, env_id: str, deblur: str, version: str) -> EnvData:
    crops = read_table(
        root, "crops", filters=[("env_id", "=", env_id), ("map_version", "=", version)]
    )
    if crops.num_rows == 0:
        raise DataError(f"map {version} of {env_id!r} has no crops")
    links_t = read_table(
        root, "photo_links", filters=[("env_id", "=", env_id), ("map_version", "=", version)]
    )
    links = dict(
        zip(links_t["object_name"].to_pylist(), links_t["instance_id"].to_pylist(), strict=True)
    )
    sources = sorted(set(links_t["link_source"].to_pylist()))
    photos = read_table(
        root,
        "photos",
        filters=[("env_id", "=", env_id), ("object_name", "in", sorted(links))],
        columns=[c for c in get_spec("photos").schema.names if c not in _PHOTO_BYTES],
    )
    return EnvData(
        root,
        env_id,
        version,
        deblur,
        crops.sort_by("crop_id"),
        photos,
        links,
        "+".join(sources) if sources else "none",
    )
