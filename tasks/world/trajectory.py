"""The robot's exploration path: drive through every room and spin at each room's viewpoints.

A differential-drive base: straight drives and turns on the spot, each with smooth (cosine
ramped) velocity, stretched so the whole path takes exactly the requested duration.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from tasks.world.layout import Door, Layout

F64 = NDArray[np.float64]

DRIVE_SPEED = 0.4  # m/s before stretching to the duration
TURN_SPEED = 0.5  # rad/s
RAMP = 0.15  # fraction of each motion spent accelerating (and decelerating)


def _wrap(a: float) -> float:
    return float((a + np.pi) % (2 * np.pi) - np.pi)


def _progress(tau: float) -> float:
    """Fraction of a motion done at normalised time tau (cosine ramps, constant cruise)."""
    r = RAMP
    tau = min(max(tau, 0.0), 1.0)

    def ramp(x: float) -> float:
        return float(x - r / np.pi * np.sin(np.pi * x / r)) / 2

    if tau < r:
        g = ramp(tau)
    elif tau > 1 - r:
        g = (1 - r) - ramp(1 - tau)
    else:
        g = r / 2 + (tau - r)
    return float(g / (1 - r))


@dataclass
class Motion:
    start: tuple[float, float, float]  # x, y, yaw
    end: tuple[float, float, float]  # yaw may differ from start by more than pi (spins)
    duration: float


@dataclass
class Trajectory:
    motions: list[Motion]
    starts: F64  # start time of each motion

    @property
    def duration(self) -> float:
        return float(self.starts[-1] + self.motions[-1].duration)

    def pose2d(self, t: float) -> tuple[float, float, float]:
        i = int(
            np.clip(np.searchsorted(self.starts, t, side="right") - 1, 0, len(self.motions) - 1)
        )
        m = self.motions[i]
        g = _progress((t - self.starts[i]) / m.duration)
        x = m.start[0] + g * (m.end[0] - m.start[0])
        y = m.start[1] + g * (m.end[1] - m.start[1])
        yaw = m.start[2] + g * (m.end[2] - m.start[2])
        return float(x), float(y), _wrap(yaw)

    def base_pose(self, t: float) -> F64:
        """world_T_base_link at time t (s from the start)."""
        x, y, yaw = self.pose2d(t)
        c, s = np.cos(yaw), np.sin(yaw)
        m = np.eye(4)
        m[:2, :2] = [[c, -s], [s, c]]
        m[:2, 3] = (x, y)
        return m


def _door_points(door: Door, towards: tuple[float, float]) -> list[tuple[float, float]]:
    """Points 0.5 m either side of a doorway, ordered in the direction of travel."""
    off = 0.5
    if door.vertical:
        a, b = (door.x - off, door.y), (door.x + off, door.y)
        return [a, b] if towards[0] > door.x else [b, a]
    a, b = (door.x, door.y - off), (door.x, door.y + off)
    return [a, b] if towards[1] > door.y else [b, a]


def _route(layout: Layout) -> list[tuple[tuple[float, float], bool]]:
    """Waypoints (position, spin here?) visiting every room."""
    rooms = {r.name: r for r in layout.rooms}
    doors = {frozenset(d.rooms): d for d in layout.doors}

    def through(a: str, b: str) -> list[tuple[tuple[float, float], bool]]:
        return [(p, False) for p in _door_points(doors[frozenset((a, b))], rooms[b].centre)]

    hall, living, kitchen = rooms["hall"], rooms["living"], rooms["kitchen"]
    bedroom, study = rooms["bedroom"], rooms["study"]
    route: list[tuple[tuple[float, float], bool]] = [(hall.viewpoints[0], False)]
    route += through("hall", "living")
    route += [(living.viewpoints[1], True), (living.viewpoints[0], True)]
    route += [*through("living", "kitchen"), (kitchen.viewpoints[0], True)]
    route += through("kitchen", "living")
    route += through("living", "hall")
    route += [*through("hall", "bedroom"), (bedroom.viewpoints[0], True)]
    route += through("bedroom", "hall")
    route += [*through("hall", "study"), (study.viewpoints[0], True)]
    return route


def exploration_trajectory(layout: Layout, duration: float) -> Trajectory:
    route = _route(layout)
    motions: list[Motion] = []
    (x, y), _ = route[0]
    yaw = -np.pi / 2
    spin = False
    for (px, py), spin_next in route[1:]:
        turn = _wrap(float(np.arctan2(py - y, px - x)) - yaw)
        if spin:  # look around: reach the new heading the long way round (at least 180 deg)
            turn = turn - 2 * np.pi * (1.0 if turn >= 0 else -1.0)
        if abs(turn) > 1e-3:
            motions.append(Motion((x, y, yaw), (x, y, yaw + turn), abs(turn) / TURN_SPEED))
            yaw += turn
        dist = float(np.hypot(px - x, py - y))
        motions.append(Motion((x, y, yaw), (px, py, yaw), dist / DRIVE_SPEED))
        x, y, spin = px, py, spin_next
    if spin:
        motions.append(Motion((x, y, yaw), (x, y, yaw + 2 * np.pi), 2 * np.pi / TURN_SPEED))
    natural = sum(m.duration for m in motions)
    for m in motions:
        m.duration *= duration / natural
    starts = np.concatenate([[0.0], np.cumsum([m.duration for m in motions])[:-1]])
    return Trajectory(motions, starts)
