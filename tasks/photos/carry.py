"""Manual links of an earlier map version, carried to a rebuilt map through its instance matches.

Ground-truth and retrieval links are recomputed for every map version; a link a person made is
not, so it follows its instance to the new version when the instance was matched there.
"""

from __future__ import annotations

import pyarrow as pa

from tasks.photos.links import Link


def carried_manual_links(previous_links: pa.Table, matches: pa.Table) -> list[Link]:
    """The previous version's manual links whose instance the new version kept (by its stable
    id); links to instances that are gone are dropped."""
    kept = {
        int(r["previous_instance_id"]): int(r["instance_id"])
        for r in matches.select(["status", "instance_id", "previous_instance_id"]).to_pylist()
        if r["status"] == "matched"
    }
    rows = previous_links.select(["object_name", "instance_id", "link_source", "confidence"])
    return [
        Link(r["object_name"], kept[int(r["instance_id"])], r["confidence"], "manual")
        for r in sorted(rows.to_pylist(), key=lambda r: str(r["object_name"]))
        if r["link_source"] == "manual" and int(r["instance_id"]) in kept
    ]
