"""Options of the instance voxel map."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, Field

ImageEdge = Literal["top", "bottom", "left", "right"]


class MapConfig(BaseModel):
    """Voxel sizes, which depth pixels are fused, and when segments become or join instances."""

    voxel_size: float = Field(default=0.02, gt=0, description="instance voxel edge, metres")
    occupancy_voxel: float = Field(
        default=0.05, gt=0, description="occupancy / free-space voxel edge, metres"
    )
    depth_max: float = Field(default=4.0, gt=0, description="depth beyond this is ignored, metres")
    pixel_stride: int = Field(
        default=3, ge=1, description="fuse every n-th depth pixel in each image direction"
    )
    min_segment_px: int = Field(
        default=150,
        ge=1,
        description="full-resolution pixels a segment needs to start a new instance; smaller"
        " segments can still join existing instances",
    )
    min_observations: int = Field(
        default=3, ge=1, description="frames an instance must be seen in to survive finalize()"
    )
    min_voxels: int = Field(
        default=10, ge=1, description="voxels an instance must hold to survive finalize()"
    )
    cluster_gap_voxels: int = Field(
        default=1,
        ge=0,
        description="finalize() keeps only the largest cluster of each instance's voxels, voxels"
        " within this many voxels of each other counting as one cluster (0 keeps all voxels)",
    )
    max_instance_extent_m: float = Field(
        default=0.36,
        gt=0,
        description="instances whose bounding box is longer than this on any side after"
        " finalize() are structure (walls, furniture), not objects, and are dropped",
    )
    association_min_overlap: float = Field(
        default=0.2,
        gt=0,
        le=1,
        description="fraction of a segment's points that must fall in an instance's voxels for"
        " the one-to-one assignment to pair them",
    )
    split_min_overlap: float = Field(
        default=0.5,
        gt=0,
        le=1,
        description="a segment left unpaired joins the instance holding this fraction of its"
        " points (an over-segmented object) instead of starting a new one",
    )
    merge_overlap: float = Field(
        default=0.2,
        gt=0,
        le=1,
        description="fraction of a paired segment's points inside a second instance that counts"
        " as the two instances co-occurring in that frame",
    )
    merge_touching_contact: float | None = Field(
        default=0.3,
        ge=0,
        description="finalize() joins instances whose voxels touch when the voxels of each lying"
        " next to the other number at least this fraction of the smaller instance (an object"
        " that every frame cut at the same depth step, such as a doll's head and body), as long"
        " as the joined instance stays within max_instance_extent_m; None keeps them apart",
    )
    min_outline_steps: float | None = Field(
        default=0.2,
        ge=0,
        le=1,
        description="finalize() drops instances whose segments' outlines were depth steps (the"
        " measured depth just outside lies more than outline_step_m beyond the segment's surface"
        " carried on across the outline) at fewer than this share of the outline samples:"
        " pieces cut out of walls and furniture run on flush all round, objects stand out from"
        " what is behind them; None keeps every instance",
    )
    outline_step_m: float = Field(
        default=0.03, gt=0, description="depth step that counts as an outline standing out, metres"
    )
    min_whole_views: int | None = Field(
        default=None,
        ge=1,
        description="finalize() drops instances fewer of whose segments than this were seen"
        " whole: clear of the image edges in whole_view_edges, with at most max_hidden_outline"
        " of their outline samples hidden by something nearer. Segmentation passes a piece of"
        " a wall seen through a gap, or a furniture edge running out of the side of the image,"
        " only where an occluder or the image edge cuts it short; seen whole it is too big to"
        " be an object. None (the default; see README, map quality and retrieval) keeps every"
        " instance",
    )
    whole_view_edges: tuple[ImageEdge, ...] = Field(
        default=("left", "right"),
        description="image edges a segment seen whole must keep clear of. The top is not one:"
        " objects on shelves above the camera run out of it whenever the robot is near them."
        " Adding 'bottom' also drops table legs and the feet of walls (a robot's camera rides"
        " high enough to see objects on supports above the image's bottom edge), but a"
        " hand-held camera close to a table cuts the objects on it at the bottom edge",
    )
    max_hidden_outline: float = Field(
        default=0.5,
        ge=0,
        le=1,
        description="share of a segment's outline samples that may be hidden by something"
        " nearer (the measured depth just outside lies more than outline_step_m in front of"
        " the segment's surface carried on) for it to count as seen whole",
    )
    merge_min_frames: int = Field(
        default=1000, ge=1, description="co-occurring frames after which two instances are merged"
    )
    floor_z: float | None = Field(
        default=None,
        description="floor height in the world frame (z up); None estimates it as the most"
        " populated occupied height",
    )
    robot_height: float = Field(
        default=1.2, gt=0, description="obstacles up to this height above the floor block a cell"
    )
    step_height: float = Field(
        default=0.08, ge=0, description="occupied voxels lower than this above the floor are floor"
    )

    @property
    def max_instance_side_voxels(self) -> int:
        """max_instance_extent_m in whole voxels (an instance of that many voxels on a side is
        still an object; the small epsilon absorbs float error such as 0.36 / 0.02 = 17.99...)."""
        return int(self.max_instance_extent_m / self.voxel_size + 1e-6)
