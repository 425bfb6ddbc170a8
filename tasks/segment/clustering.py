"""Object candidates from geometry: clusters standing off the supports, flat items lying on them."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from tasks.segment.config import SegmentConfig
from tasks.segment.geometry import F32, Mask, WorkingFrame, boundary_mask, dot3, label_extents
from tasks.segment.support_planes import support_regions

Labels = NDArray[np.int32]
_GROW_STEPS = 2


@dataclass(frozen=True)
class GeometricSegments:
    """Working-resolution labels (0 = none) and the structure (supports, walls, furniture)."""

    labels: Labels
    structure: Mask


def segment_geometry(frame: WorkingFrame, up: F32, config: SegmentConfig) -> GeometricSegments:
    supports, support_count = support_regions(frame, up, config)
    on_support = supports > 0
    edges = boundary_mask(frame, config)

    cuts = {"depth": edges.depth, "geometric": edges.geometric, "any": edges.any}[
        config.raised_edges
    ]
    raised_mask = frame.valid & ~on_support & ~_facing_down(frame, up, config)
    raised_count, raised = _components(raised_mask & ~cuts)
    furniture = np.zeros(raised_count + 1, dtype=bool)
    if config.recut_colour_edge is not None:
        raised_count, raised, furniture = _recut(
            frame, raised, raised_count, raised_mask & ~edges.strong, config
        )
    flat_mask = _off_colour(frame, up, supports, support_count, config) & ~edges.geometric
    flat_count, flat = _components(flat_mask)
    clusters = np.where(flat > 0, flat + raised_count, raised).astype(np.int32)
    furniture = np.concatenate([furniture, np.zeros(flat_count, dtype=bool)])
    labels, too_big = _sized(
        frame, clusters, raised_count + flat_count, ~on_support, furniture, config
    )

    structure = (on_support & (labels == 0)) | too_big[clusters]
    return GeometricSegments(_relabel(labels), structure)


def _facing_down(frame: WorkingFrame, up: F32, config: SegmentConfig) -> Mask:
    """Surfaces facing down (the undersides of shelf boards, tables and counters above the
    camera): furniture, as no object on a support shows its underside to a robot's camera."""
    cos = np.float32(np.cos(np.deg2rad(config.horizontal_deg)))
    return np.asarray(frame.has_normal & (dot3(frame.normals, up) < -cos))


def _recut(
    frame: WorkingFrame, clusters: Labels, count: int, allowed: Mask, config: SegmentConfig
) -> tuple[int, Labels, NDArray[np.bool_]]:
    """Clusters too big to be objects, cut again inside ``allowed`` (no strong boundary). The
    largest piece of a cluster is the furniture itself, and so is every piece whose mean colour
    lies within ``flat_colour_distance`` of that piece's (its texture cut it); the rest are
    object candidates. Returns the new count and labels (candidate pieces numbered after the
    clusters) and per label whether it is furniture (a cut cluster)."""
    area = np.bincount(clusters.ravel(), minlength=count + 1)
    big = _too_big(area, label_extents(clusters, count, frame), clusters.size, config)
    big[0] = False
    inside = big[clusters]
    if not inside.any():
        return count, clusters, big
    n_pieces, pieces = _components(inside & allowed)
    parent = np.zeros(n_pieces + 1, dtype=np.int64)
    parent[pieces.ravel()] = clusters.ravel()
    parent[0] = 0
    piece_area = np.bincount(pieces.ravel(), minlength=n_pieces + 1)
    piece_area[0] = 0
    by_size = np.lexsort((piece_area, parent))  # within each parent, the largest piece last
    largest = np.zeros(count + 1, dtype=np.int64)
    largest[parent[by_size]] = by_size
    colours = _mean_colours(frame, pieces, n_pieces)
    step = colours - colours[largest[parent]]
    own = np.einsum("ij,ij->i", step, step) <= np.float32(config.flat_colour_distance**2)
    own[0] = True
    # Furniture pieces keep their cluster's id, so they hold their pixels while the candidates
    # grow back over their cut boundaries, and are dropped with it.
    kept = np.where(own[pieces], clusters, pieces + count)
    furniture = np.concatenate([big, np.zeros(n_pieces, dtype=bool)])
    return count + n_pieces, np.where(inside, kept, clusters).astype(np.int32), furniture


def _mean_colours(frame: WorkingFrame, labels: Labels, count: int) -> F32:
    """Mean CIELAB colour of each label 0..count (rows)."""
    flat = labels.ravel()
    n = np.maximum(np.bincount(flat, minlength=count + 1), 1)
    sums = [np.bincount(flat, weights=c.ravel(), minlength=count + 1) for c in frame.lab]
    return (np.stack(sums, axis=1) / n[:, None]).astype(np.float32)


def _sized(
    frame: WorkingFrame,
    clusters: Labels,
    count: int,
    grow_into: Mask,
    furniture: NDArray[np.bool_],
    config: SegmentConfig,
) -> tuple[Labels, NDArray[np.bool_]]:
    """The object-sized clusters, grown back over their cut boundary (inside ``grow_into``, and
    over pixels with no depth with ``grow_over_missing_depth``), and per cluster id whether it
    is too big to be an object (``furniture`` ones always are).

    Pixel area and thickness are measured after growing: on a small or far object the cut ring
    is a large share of its pixels. The 3D extent is measured before, as the ring also holds
    pixels from across a depth step, which would stretch it to the surface behind."""
    extent = label_extents(clusters, count, frame)
    allowed = frame.valid & grow_into
    if config.grow_over_missing_depth:
        allowed |= ~frame.valid
    clusters = _grow(clusters, allowed)
    area, longer_side = _areas_and_sides(clusters, count)
    thickness = area / np.maximum(longer_side, 1)
    too_big = furniture | _too_big(area, extent, clusters.size, config)
    keep = (
        (area * frame.scale**2 >= config.min_segment_area_px)
        & (thickness * frame.scale >= config.min_thickness_px)
        & (extent >= config.min_object_size_m)
        & ~too_big
    )
    keep[0] = too_big[0] = False
    return np.where(keep[clusters], clusters, 0).astype(np.int32), too_big


def _too_big(
    area: NDArray[np.int64], extent: F32, image_px: int, config: SegmentConfig
) -> NDArray[np.bool_]:
    """Per label: more of the image or a longer 3D diagonal than an object can have."""
    return np.asarray(
        (area > config.max_segment_area_fraction * image_px) | (extent > config.max_object_size_m)
    )


def _areas_and_sides(labels: Labels, count: int) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Pixel count and longer bounding-box side of each label 0..count."""
    at = np.flatnonzero(labels.ravel())
    flat = labels.ravel()[at]
    area = np.bincount(flat, minlength=count + 1)
    rows = at // labels.shape[1]  # np.divmod is 4x slower than // and a multiply
    cols = at - rows * labels.shape[1]
    side = np.zeros(count + 1, dtype=np.int64)
    for coord, size in ((rows, labels.shape[0]), (cols, labels.shape[1])):
        # Which labels occur at each row (column): the first and last are the box's edges.
        present = np.bincount(coord * (count + 1) + flat, minlength=size * (count + 1)) > 0
        present = present.reshape(size, count + 1)
        seen = present.any(axis=0)
        first = np.argmax(present, axis=0)
        last = size - 1 - np.argmax(present[::-1], axis=0)
        side = np.maximum(side, np.where(seen, last - first + 1, 0))
    return area, side


def _components(mask: Mask) -> tuple[int, Labels]:
    count, labels = cv2.connectedComponents(mask.astype(np.uint8), connectivity=4)
    return count - 1, np.asarray(labels, dtype=np.int32)


def _off_colour(
    frame: WorkingFrame, up: F32, supports: Labels, support_count: int, config: SegmentConfig
) -> Mask:
    """Support pixels whose colour is far from their support's median colour; supports further
    below the camera than ``flat_max_drop_m`` (the floor under a robot's camera) are skipped, as
    floor patterns are not objects."""
    limit_sq = np.float32(config.flat_colour_distance**2)
    off: Mask = np.zeros(supports.shape, dtype=bool)
    for piece in range(1, support_count + 1):
        rows, cols = np.nonzero(supports == piece)
        if -float(np.median(frame.points[:, rows, cols].T @ up)) > config.flat_max_drop_m:
            continue
        colours = frame.lab[:, rows, cols].T
        diff = colours - np.median(colours, axis=0).astype(np.float32)
        far = np.einsum("ij,ij->i", diff, diff) > limit_sq
        off[rows[far], cols[far]] = True
    # Closing fills the print on magazines and covers, whose ink may match the support's colour.
    closed = cv2.morphologyEx(off.astype(np.uint8), cv2.MORPH_CLOSE, np.ones((3, 3), np.uint8))
    return closed.astype(bool) & (supports > 0)


def _grow(labels: Labels, allowed: Mask) -> Labels:
    """Give boundary pixels back to a neighbouring segment (the highest label wins ties)."""
    kernel = np.ones((3, 3), np.uint8)
    grown = labels
    for _ in range(_GROW_STEPS):
        dilated = cv2.dilate(grown.astype(np.float32), kernel).astype(np.int32)
        grown = np.where((grown == 0) & allowed, dilated, grown)
    return grown


def _relabel(labels: Labels) -> Labels:
    present = np.flatnonzero(np.bincount(labels.ravel())[1:]) + 1
    remap = np.zeros(int(labels.max()) + 1, dtype=np.int32)
    remap[present] = np.arange(1, len(present) + 1, dtype=np.int32)
    return remap[labels]
