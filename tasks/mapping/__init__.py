"""Semantic instance voxel map: segment fusion, occupancy layer, ray-cast instance masks."""

from tasks.mapping.config import MapConfig
from tasks.mapping.instance_map import InstanceMap, InstanceSummary
from tasks.mapping.render import InstanceRenderer, render_instance_mask

__all__ = [
    "InstanceMap",
    "InstanceRenderer",
    "InstanceSummary",
    "MapConfig",
    "render_instance_mask",
]
