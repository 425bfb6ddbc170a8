"""Settings of the segmentation stage."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from pydantic import BaseModel, Field


class SegmentConfig(BaseModel):
    """How frames are cut into object candidates.

    Pixel areas are in full-resolution pixels whatever ``downscale`` is, so a config keeps its
    meaning when the working resolution changes.
    """

    method: Literal["geometric", "fastsam"] = "geometric"
    """``geometric`` needs no weights; ``fastsam`` runs FastSAM from ``fastsam_weights``."""

    fastsam_weights: Path | None = None
    """FastSAM checkpoint (e.g. FastSAM-s.pt); required when ``method`` is ``fastsam``."""

    world_z_up: bool = True
    """Whether ``camera_to_world`` maps into a world whose +z is up. When False (e.g. 7-Scenes,
    whose world frame is arbitrary) or when no pose is given, gravity is estimated from the
    normals of the depth image, assuming the dominant horizontal surfaces face up."""

    downscale: int = Field(2, ge=1, le=8)
    """Work at 1/downscale of the input resolution; labels are upsampled with nearest."""

    min_depth_m: float = Field(0.3, gt=0)
    """Depth below this is treated as invalid (sensor minimum range)."""

    max_depth_m: float = Field(4.0, gt=0)
    """Depth beyond this is treated as invalid: far surfaces are too noisy to segment."""

    depth_smoothing_px: int = Field(3, ge=1)
    """Box filter size (working pixels) applied to depth before normals are taken."""

    depth_edge_ratio: float = Field(0.02, gt=0)
    """A depth jump between neighbouring working pixels larger than this fraction of the depth
    separates segments (0.02 = 2 cm at 1 m)."""

    normal_edge_deg: float = Field(40.0, gt=0, lt=180)
    """Neighbouring normals more than this many degrees apart separate segments (box edges, the
    crease between an object and the surface it leans on)."""

    raised_edges: Literal["depth", "geometric", "any"] = "geometric"
    """Which boundaries cut the pixels off the supports into object candidates: depth jumps only
    (robust to depth noise and texture: small objects stay whole), depth and normal creases
    (also the crease where an object meets a board it stands on), or any boundary including
    colour. Flat items on supports are always cut by colour. Surfaces facing down are never
    candidates."""

    colour_edge: float = Field(22.0, gt=0)
    """CIELAB distance (OpenCV 8-bit scale) between neighbouring working pixels that separates
    segments; splits touching objects of different colours at the same depth."""

    recut_colour_edge: float | None = Field(35.0, gt=0)
    """Candidates too big to be objects (furniture) are cut again along depth and normal
    boundaries and colour steps of at least this CIELAB distance; the pieces whose mean colour
    differs by more than ``flat_colour_distance`` from the candidate's largest piece (the
    furniture's own colour) are object candidates: a bottle standing on the front edge of a
    shelf board meets it with no depth step or crease, and without this it is dropped with the
    shelf. None drops such candidates whole."""

    horizontal_deg: float = Field(20.0, gt=0, lt=90)
    """Surfaces whose normal is within this angle of up are candidates for support planes."""

    plane_distance_m: float = Field(0.02, gt=0)
    """Points this close to a support plane's height belong to it (the RANSAC inlier distance
    of a plane fit, applied along gravity)."""

    min_plane_fraction: float = Field(0.01, gt=0, lt=1)
    """A height peak must hold this fraction of the valid pixels to count as a support plane."""

    max_planes: int = Field(10, ge=0)
    """At most this many support planes (floor, table, counter, shelves) are removed."""

    min_support_size_m: float = Field(0.45, gt=0)
    """Connected pieces of a support plane smaller than this (3D bounding-box diagonal) are object
    tops, not supports, and stay object candidates."""

    flat_colour_distance: float = Field(30.0, gt=0)
    """CIELAB distance from a support plane's median colour above which plane pixels are taken as
    flat objects lying on it (magazines, books, papers), which depth alone cannot separate."""

    flat_max_drop_m: float = Field(0.85, gt=0)
    """Flat objects are only looked for on supports at most this far below the camera: lower ones
    are the floor (a robot's camera is about 1 m up), whose tiles and patterns are not objects."""

    grow_over_missing_depth: bool = False
    """Whether segments are also grown over the pixels with no depth next to them before the
    size and thickness rules below are applied. A depth camera drops the pixels along an
    object's silhouette; on a thin object (a doll's limbs, a pole) too few are left to pass
    ``min_thickness_px``. Pixels with no depth give the map no point, so this changes which
    segments pass, not what is fused. Off by default: see README (map quality and retrieval)."""

    min_segment_area_px: int = Field(150, ge=1)
    """Segments smaller than this many full-resolution pixels are dropped."""

    min_thickness_px: float = Field(6.0, ge=0)
    """Segments thinner than this (area over the longer bounding-box side, full-resolution pixels)
    are dropped: seams, table rims and shadow lines rather than objects."""

    max_segment_area_fraction: float = Field(0.25, gt=0, le=1)
    """Segments covering more than this fraction of the image are dropped (walls, furniture)."""

    min_object_size_m: float = Field(0.03, gt=0)
    """Segments whose 3D bounding-box diagonal is below this are dropped as noise."""

    max_object_size_m: float = Field(0.5, gt=0)
    """Segments whose 3D bounding-box diagonal exceeds this are structure (walls, cabinets)."""

    fastsam_image_size: int = Field(640, ge=32)
    """Inference size passed to FastSAM."""

    fastsam_confidence: float = Field(0.4, ge=0, le=1)
    """FastSAM masks with a lower confidence are dropped."""

    fastsam_iou: float = Field(0.9, gt=0, le=1)
    """IoU threshold of FastSAM's non-maximum suppression."""

    max_structure_overlap: float = Field(0.6, gt=0, le=1)
    """FastSAM masks with more than this fraction of their pixels on floor, wall or support
    structure found from depth are dropped."""
