"""Prefect task: link each photographed object to a map instance (photo_links)."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.compute as pc
from prefect import task
from prefect.cache_policies import NO_CACHE

from tasks.benchmark.ground_truth import (
    LINK_TOLERANCE_VOXELS,
    WorldTruth,
    links_from_truth,
    match_map,
)
from tasks.datasets import current_map_version
from tasks.encoders.embed import embed_images
from tasks.encoders.framing import frame_photos, reference_encoder
from tasks.encoders.versions import PRETRAINED_SIZE
from tasks.frame_codec import DecodedImages
from tasks.photos.carry import carried_manual_links
from tasks.photos.links import (
    Link,
    apply_overrides,
    link_by_ground_truth,
    link_by_retrieval,
    links_table,
    read_link_overrides,
)
from tasks.warehouse.fingerprint import fingerprint_file, fingerprint_json, source_fingerprint
from tasks.warehouse.location import WarehouseRoot
from tasks.warehouse.stages import (
    StageKey,
    StageOutcome,
    last_run_fingerprint,
    record_stage_run,
)
from tasks.warehouse.store import (
    partition_fingerprint,
    read_partition,
    read_table,
    write_partition,
)

RETRIEVAL_MARGIN = 0.05


def retrieval_links(
    warehouse: WarehouseRoot, env_id: str, map_version: str, margin: float
) -> tuple[list[Link], dict[str, float]]:
    """Pretrained-encoder links: objects whose best instance does not stand out stay unlinked."""
    photos = read_table(warehouse, "photos", filters=[("env_id", "=", env_id)])
    photos = photos.filter(pc.equal(photos["split"], "train"))
    crops = read_table(
        warehouse, "crops", filters=[("env_id", "=", env_id), ("map_version", "=", map_version)]
    )
    if photos.num_rows == 0 or crops.num_rows == 0:
        return [], {}
    encoder = reference_encoder()
    imgs = DecodedImages(photos["image_jpeg"].to_pylist())
    crop_imgs = DecodedImages(crops["jpeg"].to_pylist())
    crop_vecs = embed_images(encoder, crop_imgs, size=PRETRAINED_SIZE)
    photo_vecs = frame_photos(imgs, crop_vecs, encoder, size=PRETRAINED_SIZE).vectors
    names = photos["object_name"].to_pylist()
    per_object = {
        n: photo_vecs[[i for i, m in enumerate(names) if m == n]] for n in sorted(set(names))
    }
    linked = link_by_retrieval(
        per_object, crop_vecs, np.asarray(crops["instance_id"].to_numpy()), margin
    )
    return linked.links, linked.unlinked


def previous_manual_links(
    warehouse: WarehouseRoot, env_id: str, map_version: str
) -> list[Link]:
    """Manual links of the map version this one was matched against, by this one's ids."""
    matches = read_partition(
        warehouse, "instance_matches", {"env_id": env_id, "map_version": map_version}
    )
    previous = sorted({v for v in matches["previous_map_version"].to_pylist() if v})
    if not previous:
        return []
    links = read_partition(
        warehouse, "photo_links", {"env_id": env_id, "map_version": previous[0]}
    )
    return carried_manual_links(links, matches)


@task(name="link-photos", cache_policy=NO_CACHE)
def link_photos_task(
    warehouse: WarehouseRoot,
    env_id: str,
    deblur: str,
    ground_truth: Path | None,
    overrides: Path | None,
    margin: float = RETRIEVAL_MARGIN,
) -> dict[str, Any]:
    """Ground truth of the demo world when given (benchmark mode), else pretrained retrieval;
    manual links of the previous map version, carried over by instance matches, override
    either, and a CSV of manual links overrides all of them."""
    started = time.time_ns()
    map_version = current_map_version(warehouse, env_id, deblur)
    photos = read_table(
        warehouse, "photos", filters=[("env_id", "=", env_id)], columns=["fingerprint"]
    )
    carried = previous_manual_links(warehouse, env_id, map_version)
    inputs = {
        "map": map_version,
        "carried": [(lk.object_name, lk.instance_id) for lk in carried],
        "margin": margin,
        "photos": sorted(set(photos["fingerprint"].to_pylist())),
        "truth": fingerprint_file(ground_truth / "gt" / "objects.json") if ground_truth else None,
        "overrides": fingerprint_file(overrides) if overrides else None,
        "code": source_fingerprint("tasks/photos", "tasks/benchmark", "tasks/encoders"),
    }
    input_fp = fingerprint_json(inputs)
    values = {"env_id": env_id, "map_version": map_version}
    if (
        last_run_fingerprint(warehouse, env_id, "link") == input_fp
        and partition_fingerprint(warehouse, "photo_links", values) is not None
    ):
        linked = read_partition(warehouse, "photo_links", values).num_rows
        return {"map_version": map_version, "cached": True, "linked": linked}
    unlinked: dict[str, float] = {}
    if ground_truth is not None:
        truth = WorldTruth(ground_truth)
        voxels = read_partition(warehouse, "voxels", {"env_id": env_id, "map_version": map_version})
        poses = read_table(warehouse, "poses", filters=[("env_id", "=", env_id)])
        matched = match_map(truth, voxels, poses, tolerance_voxels=LINK_TOLERANCE_VOXELS)
        links = link_by_ground_truth(links_from_truth(truth, matched["object_of_instance"]))
        unlinked = {n: 0.0 for n in truth.targets if n not in {lk.object_name for lk in links}}
    else:
        links, unlinked = retrieval_links(warehouse, env_id, map_version, margin)
    links = apply_overrides(links, carried)
    if overrides is not None:
        links = apply_overrides(links, read_link_overrides(overrides))
    # An instance no frame shows large enough has no crops: nothing to retrieve it by.
    cropped = set(read_table(warehouse, "crops", filters=[("env_id", "=", env_id),
                                                          ("map_version", "=", map_version)],
                             columns=["instance_id"])["instance_id"].to_pylist())
    without = [lk.object_name for lk in links if lk.instance_id not in cropped]
    links = [lk for lk in links if lk.instance_id in cropped]
    fp = fingerprint_json([(lk.object_name, lk.instance_id, lk.link_source) for lk in links])
    write_partition(
        warehouse, "photo_links", links_table(links, env_id, map_version, fp), fp, values=values
    )
    sources = sorted({lk.link_source for lk in links})
    detail = {
        "map_version": map_version,
        "linked": len(links),
        "unlinked": sorted(unlinked),
        "linked_instance_without_crops": sorted(without),
        "carried_manual": [lk.object_name for lk in carried],
        "link_source": sources,
        "cached": False,
    }
    record_stage_run(
        warehouse,
        StageKey(env_id),
        StageOutcome("link", input_fp, False, len(links), 0, detail),
        {"deblur": deblur, "margin": margin},
        {"inputs": input_fp},
        None,
        started,
        partition=values,
    )
    return detail
