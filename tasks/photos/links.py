"""Which map instance each photographed object is: ground truth, retrieval, or a manual file."""

from __future__ import annotations

import csv
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pyarrow as pa

from schemas import validate


@dataclass(frozen=True)
class Link:
    object_name: str
    instance_id: int
    confidence: float | None
    link_source: str  # 'ground_truth' | 'retrieval' | 'manual'


@dataclass(frozen=True)
class RetrievalLinking:
    links: list[Link]
    unlinked: dict[str, float] = field(default_factory=dict)  # object -> its too-small margin


def link_by_ground_truth(object_instances: Mapping[str, int]) -> list[Link]:
    return [
        Link(name, int(instance), 1.0, "ground_truth")
        for name, instance in sorted(object_instances.items())
    ]


def link_by_retrieval(
    photo_embeddings: Mapping[str, np.ndarray],
    crop_embeddings: np.ndarray,
    crop_instance: np.ndarray,
    margin: float,
) -> RetrievalLinking:
    """Link each object to the instance whose best crop is most like its photos, if clearly so.

    Instance score = max over its crops of the mean similarity to the object's photos.  The link
    is kept only when the best score beats the second best by ``margin``; confidence is that gap.
    """
    instances = np.unique(crop_instance)
    links, unlinked = [], {}
    for name, photos in sorted(photo_embeddings.items()):
        mean_sim = (photos @ crop_embeddings.T).mean(axis=0)
        scores = np.array([mean_sim[crop_instance == i].max() for i in instances])
        order = np.argsort(-scores, kind="stable")
        gap = float(scores[order[0]] - scores[order[1]]) if len(order) > 1 else float("inf")
        if gap >= margin:
            links.append(Link(name, int(instances[order[0]]), gap, "retrieval"))
        else:
            unlinked[name] = gap
    return RetrievalLinking(links, unlinked)


def read_link_overrides(path: Path) -> list[Link]:
    """A CSV with header ``object_name,instance_id``: links a person decided."""
    with path.open(newline="", encoding="utf-8") as fh:
        reader = csv.DictReader(fh)
        if reader.fieldnames is None or {"object_name", "instance_id"} - set(reader.fieldnames):
            raise ValueError(f"{path}: header must be object_name,instance_id")
        links = []
        for line, row in enumerate(reader, start=2):
            name, instance = (row["object_name"] or "").strip(), (row["instance_id"] or "").strip()
            if not name or not instance.lstrip("-").isdigit():
                raise ValueError(f"{path}:{line}: bad row {row}")
            links.append(Link(name, int(instance), None, "manual"))
    return links


def apply_overrides(links: list[Link], overrides: list[Link]) -> list[Link]:
    """Manual links replace any other link of the same object."""
    manual = {link.object_name for link in overrides}
    return [link for link in links if link.object_name not in manual] + list(overrides)


def links_table(links: list[Link], env_id: str, map_version: str, fingerprint: str) -> pa.Table:
    names = [link.object_name for link in links]
    if len(set(names)) != len(names):
        raise ValueError("an object is linked twice; apply_overrides first")
    n = len(links)
    table = pa.table(
        {
            "robot_id": pa.nulls(n, pa.string()),
            "env_id": [env_id] * n,
            "object_name": pa.array(names, pa.string()),
            "map_version": [map_version] * n,
            "instance_id": pa.array([link.instance_id for link in links], pa.int32()),
            "link_source": pa.array([link.link_source for link in links], pa.string()),
            "confidence": pa.array([link.confidence for link in links], pa.float64()),
            "fingerprint": [fingerprint] * n,
        }
    )
    return validate("photo_links", table)
