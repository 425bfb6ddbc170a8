"""Navigation goal: a reachable free floor cell near an instance, and the heading to face it."""

from __future__ import annotations

import math
from dataclasses import dataclass

from tasks.mapping.occupancy import FloorGrid

#: Horizontal distance from the centroid a goal may lie at (method.md section 1).
GOAL_RADIUS_M = 1.0


@dataclass(frozen=True)
class Goal:
    x: float
    y: float
    z: float  # the floor height
    yaw: float  # radians, counter-clockwise from +x: the heading from the goal to the centroid


def navigation_goal(grid: FloorGrid, centroid: tuple[float, float, float],
                    max_dist: float = GOAL_RADIUS_M,
                    start_xy: tuple[float, float] | None = None) -> Goal | None:
    """Nearest free cell within max_dist (horizontally) of the centroid, in the free region the
    robot can reach (start_xy's, or the largest one without it); None when there is none."""
    point = grid.free_point_near((centroid[0], centroid[1]), max_dist=max_dist, start_xy=start_xy)
    if point is None:
        return None
    x, y = float(point[0]), float(point[1])
    yaw = math.atan2(centroid[1] - y, centroid[0] - x)
    return Goal(x, y, grid.floor_z, yaw)
