"""Find the map instance a user photo shows, or say it is not in the map, and where to go."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from tasks.locate.calibration import calibration_for
from tasks.locate.context import LocateContext
from tasks.locate.goal import GOAL_RADIUS_M, Goal, navigation_goal
from tasks.locate.map_view import MapView, Point, load_map_view
from tasks.locate.scoring import instance_scores, ranked
from tasks.photos.loading import load_photo
from tasks.warehouse.location import WarehouseRoot


@dataclass(frozen=True)
class Candidate:
    instance_id: int
    score: float
    object_name: str | None  # the photographed object linked to this instance, if any


@dataclass(frozen=True)
class LocateResult:
    query_sha256: str
    model_version: str
    map_version: str
    threshold: float
    in_map: bool
    top: list[Candidate]
    instance_id: int | None  # the located instance; None when not in the map
    centroid: Point | None
    goal: Goal | None
    reason: str
    embeddings: str  # 'stored': every vector used came from the warehouse; else 'computed'

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["centroid"] = list(self.centroid) if self.centroid is not None else None
        return d


@dataclass(frozen=True)
class _Destination:
    centroid: Point | None
    goal: Goal | None
    why: str


def _destination(view: MapView, instance_id: int,
                 start_xy: tuple[float, float] | None) -> _Destination:
    centroid = view.centroids.get(instance_id)
    if centroid is None:
        return _Destination(None, None, "it is missing from the instances table, so no goal")
    if view.grid is None:
        return _Destination(centroid, None,
                            "the map has no occupancy layer (imported crops), so no goal")
    goal = navigation_goal(view.grid, centroid, start_xy=start_xy)
    if goal is None:
        return _Destination(centroid, None, f"no reachable free floor within {GOAL_RADIUS_M} m "
                                            "of its centroid, so no goal")
    return _Destination(centroid, goal, f"goal on free floor within {GOAL_RADIUS_M} m of its "
                                        "centroid")


def _linked_names(links: dict[str, int]) -> dict[int, str]:
    names: dict[int, str] = {}
    for name, instance_id in sorted(links.items()):
        names.setdefault(instance_id, name)
    return names


def locate_photo(warehouse: WarehouseRoot, env_id: str, photo: Path,
                 model_version: str | None = None, deblur: str = "none", top_k: int = 5,
                 start_xy: tuple[float, float] | None = None) -> LocateResult:
    """Rank the current map's instances for ``photo``; when the best passes the calibrated
    threshold, give its centroid and a navigation goal reachable from start_xy (where the robot
    is; by default anywhere in the largest free floor region)."""
    if top_k < 1:
        raise ValueError(f"top_k must be at least 1, got {top_k}")
    loaded = load_photo(photo)
    ctx = LocateContext(warehouse, env_id, model_version, deblur)
    threshold = calibration_for(ctx).threshold
    query = ctx.embed_photos([loaded.rgb])
    scores = instance_scores(query @ ctx.crop_vectors.T, ctx.crop_instances)
    names = _linked_names(ctx.data.links)
    top = [Candidate(i, s, names.get(i))
           for i, s in ranked(scores.instance_ids, scores.scores[0], top_k)]
    best = top[0]
    label = f"instance {best.instance_id}" + (f" ({best.object_name})" if best.object_name
                                              else "")
    in_map = best.score >= threshold
    if in_map:
        view = load_map_view(warehouse, ctx.env_id, ctx.data.map_version)
        dest = _destination(view, best.instance_id, start_xy)
        reason = f"{label} scores {best.score:.3f} >= threshold {threshold:.3f}; {dest.why}"
    else:
        dest = _Destination(None, None, "")
        reason = (f"not in the map: the best score {best.score:.3f} ({label}) is below the "
                  f"threshold {threshold:.3f}")
    return LocateResult(
        query_sha256=loaded.sha256, model_version=ctx.model_version,
        map_version=ctx.data.map_version, threshold=threshold, in_map=in_map, top=top,
        instance_id=best.instance_id if in_map else None, centroid=dest.centroid,
        goal=dest.goal, reason=reason, embeddings=ctx.embeddings_source,
    )
