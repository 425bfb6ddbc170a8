"""The apartment: rooms, walls with framed doorways, furniture and the surfaces objects stand on.

About 74 m^2 in five rooms (living room, kitchen, hall, bedroom, study). The seed jitters the
outline and the room splits; furniture stands against walls so the room centres stay free for
the robot. World frame: x east, y north, z up, floor at z = 0.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from tasks.world.shapes import Mesh, box, merge

F64 = NDArray[np.float64]

WALL_H = 2.5
WALL_T = 0.1
DOOR_W = 0.9
DOOR_H = 2.05


@dataclass
class Room:
    name: str
    x0: float
    y0: float
    x1: float
    y1: float
    viewpoints: list[tuple[float, float]] = field(default_factory=list)

    @property
    def area(self) -> float:
        return (self.x1 - self.x0) * (self.y1 - self.y0)

    @property
    def centre(self) -> tuple[float, float]:
        return ((self.x0 + self.x1) / 2, (self.y0 + self.y1) / 2)


@dataclass
class Door:
    """A doorway in a wall; `vertical` walls run along y (constant x)."""

    x: float
    y: float
    vertical: bool
    rooms: tuple[str, str]


@dataclass
class Surface:
    """A horizontal rectangle objects may stand on; `front` points from it into the room."""

    name: str
    kind: str  # table | counter | shelf
    x0: float
    y0: float
    x1: float
    y1: float
    z: float
    clearance: float
    front: tuple[float, float]

    @property
    def area(self) -> float:
        return (self.x1 - self.x0) * (self.y1 - self.y0)


@dataclass
class Part:
    name: str
    mesh: Mesh
    material: str


@dataclass
class Layout:
    rooms: list[Room]
    doors: list[Door]
    parts: list[Part]
    surfaces: list[Surface]
    materials: dict[str, tuple[str, float]]  # name -> (texture kind, metres per repeat)
    lights: list[tuple[float, float, float]]  # one ceiling light per room, same order as rooms


class _Builder:
    def __init__(self) -> None:
        self.parts: list[Part] = []
        self.surfaces: list[Surface] = []
        self.materials: dict[str, tuple[str, float]] = {}

    def material(self, name: str, kind: str, tile: float) -> str:
        self.materials.setdefault(name, (kind, tile))
        return name

    def add(self, name: str, meshes: list[Mesh], material: str) -> None:
        self.parts.append(Part(name, merge(meshes), material))

    def wall(
        self,
        name: str,
        a: float,
        b: float,
        c: float,
        vertical: bool,
        doors: list[float],
        material: str,
    ) -> None:
        """Wall from a to b along its axis at coordinate c, with doorways centred at `doors`."""
        meshes: list[Mesh] = []
        frame: list[Mesh] = []
        cuts = sorted(doors)
        start = a
        for d in cuts:
            segs = [
                (start, d - DOOR_W / 2, 0.0, WALL_H),
                (d - DOOR_W / 2, d + DOOR_W / 2, DOOR_H, WALL_H),
            ]
            for s0, s1, z0, z1 in segs:
                meshes.append(self._slab(s0, s1, c, z0, z1, WALL_T, vertical))
            # door casing: two jambs and a head piece, proud of the wall on both sides
            for s0, s1 in (
                (d - DOOR_W / 2 - 0.07, d - DOOR_W / 2),
                (d + DOOR_W / 2, d + DOOR_W / 2 + 0.07),
            ):
                frame.append(self._slab(s0, s1, c, 0.0, DOOR_H + 0.07, WALL_T + 0.05, vertical))
            frame.append(
                self._slab(
                    d - DOOR_W / 2 - 0.07,
                    d + DOOR_W / 2 + 0.07,
                    c,
                    DOOR_H,
                    DOOR_H + 0.07,
                    WALL_T + 0.05,
                    vertical,
                )
            )
            start = d + DOOR_W / 2
        meshes.append(self._slab(start, b, c, 0.0, WALL_H, WALL_T, vertical))
        self.add(name, meshes, material)
        if frame:
            self.add(name + "_frames", frame, self.material("door_frame", "laminate", 0.5))

    @staticmethod
    def _slab(
        s0: float, s1: float, c: float, z0: float, z1: float, t: float, vertical: bool
    ) -> Mesh:
        if vertical:
            return box((t, s1 - s0, z1 - z0), (c, (s0 + s1) / 2, (z0 + z1) / 2), tile=2.0)
        return box((s1 - s0, t, z1 - z0), ((s0 + s1) / 2, c, (z0 + z1) / 2), tile=2.0)

    def table(
        self,
        name: str,
        x0: float,
        y0: float,
        x1: float,
        y1: float,
        h: float,
        front: tuple[float, float],
        kind: str = "table",
    ) -> None:
        top = box((x1 - x0, y1 - y0, 0.03), ((x0 + x1) / 2, (y0 + y1) / 2, h - 0.015), tile=1.0)
        legs = [
            box((0.05, 0.05, h - 0.03), (x, y, (h - 0.03) / 2), tile=1.0)
            for x in (x0 + 0.05, x1 - 0.05)
            for y in (y0 + 0.05, y1 - 0.05)
        ]
        mat = self.material(f"wood_{len(self.surfaces) % 3}", "wood", 1.2)
        self.add(name, [top, *legs], mat)
        self.surfaces.append(Surface(name, kind, x0, y0, x1, y1, h, 1.0, front))

    def counter(
        self,
        name: str,
        x0: float,
        y0: float,
        x1: float,
        y1: float,
        h: float,
        front: tuple[float, float],
    ) -> None:
        body = box(
            (x1 - x0 - 0.04, y1 - y0 - 0.04, h - 0.04),
            ((x0 + x1) / 2, (y0 + y1) / 2, (h - 0.04) / 2),
            tile=1.0,
        )
        top = box((x1 - x0, y1 - y0, 0.04), ((x0 + x1) / 2, (y0 + y1) / 2, h - 0.02), tile=1.0)
        self.add(
            name + "_body", [body], self.material(f"cabinet_{len(self.parts) % 2}", "laminate", 1.0)
        )
        self.add(name + "_top", [top], self.material("worktop", "tiles", 0.6))
        self.surfaces.append(Surface(name, "counter", x0, y0, x1, y1, h, 1.0, front))

    def bookcase(
        self,
        name: str,
        x0: float,
        y0: float,
        x1: float,
        y1: float,
        front: tuple[float, float],
        boards: tuple[float, ...] = (0.42, 0.82, 1.22),
        height: float = 1.62,
    ) -> None:
        t = 0.025
        meshes = []
        along_x = abs(front[1]) > 0.5
        if along_x:  # front faces +-y; side panels at x0 and x1, back panel opposite the front
            meshes += [
                box((t, y1 - y0, height), (x, (y0 + y1) / 2, height / 2), tile=1.0)
                for x in (x0 + t / 2, x1 - t / 2)
            ]
            yb = y0 + t / 2 if front[1] > 0 else y1 - t / 2
            meshes.append(box((x1 - x0, t, height), ((x0 + x1) / 2, yb, height / 2), tile=1.0))
        else:
            meshes += [
                box((x1 - x0, t, height), ((x0 + x1) / 2, y, height / 2), tile=1.0)
                for y in (y0 + t / 2, y1 - t / 2)
            ]
            xb = x0 + t / 2 if front[0] > 0 else x1 - t / 2
            meshes.append(box((t, y1 - y0, height), (xb, (y0 + y1) / 2, height / 2), tile=1.0))
        levels = [0.0, *boards, height - t]
        for z in levels:
            meshes.append(
                box((x1 - x0, y1 - y0, t), ((x0 + x1) / 2, (y0 + y1) / 2, z + t / 2), tile=1.0)
            )
        mat = self.material(f"shelf_{len(self.surfaces) % 2}", "laminate", 1.0)
        self.add(name, meshes, mat)
        # the usable board area excludes side and back panels
        ix0, iy0, ix1, iy1 = x0, y0, x1, y1
        if along_x:
            ix0, ix1 = x0 + t, x1 - t
            iy0, iy1 = (y0 + t, y1) if front[1] > 0 else (y0, y1 - t)
        else:
            iy0, iy1 = y0 + t, y1 - t
            ix0, ix1 = (x0 + t, x1) if front[0] > 0 else (x0, x1 - t)
        for k, z in enumerate(boards):
            clearance = levels[k + 2] - z - t
            self.surfaces.append(
                Surface(f"{name}_board{k}", "shelf", ix0, iy0, ix1, iy1, z + t, clearance, front)
            )

    def block(
        self,
        name: str,
        size: tuple[float, float, float],
        centre: tuple[float, float, float],
        material: str,
        kind: str,
        tile: float = 1.0,
    ) -> None:
        self.add(name, [box(size, centre, tile=tile)], self.material(material, kind, tile))


def build_layout(rng: np.random.Generator) -> Layout:
    j = rng.uniform(0.97, 1.03)
    w, d = 10.0 * j, 7.4 / j
    ys = d * rng.uniform(0.56, 0.6)
    xs = w * rng.uniform(0.54, 0.57)
    xt1 = w * rng.uniform(0.37, 0.39)
    xt2 = xt1 + 1.9
    living = Room("living", 0.0, 0.0, xs, ys)
    kitchen = Room("kitchen", xs, 0.0, w, ys)
    bedroom = Room("bedroom", 0.0, ys, xt1, d)
    hall = Room("hall", xt1, ys, xt2, d)
    study = Room("study", xt2, ys, w, d)
    ydoor = ys + (d - ys) * 0.5
    doors = [
        Door(xs, ys * 0.62, True, ("living", "kitchen")),
        Door((xt1 + min(xt2, xs)) / 2, ys, False, ("living", "hall")),
        Door(xt1, ydoor, True, ("hall", "bedroom")),
        Door(xt2, ydoor, True, ("hall", "study")),
    ]
    b = _Builder()
    wall_a = b.material("wall_a", "paint", 2.0)
    wall_b = b.material("wall_b", "paint", 2.0)
    b.wall("wall_south", -WALL_T / 2, w + WALL_T / 2, 0.0, False, [], wall_a)
    b.wall("wall_north", -WALL_T / 2, w + WALL_T / 2, d, False, [], wall_b)
    b.wall("wall_west", 0.0, d, 0.0, True, [], wall_b)
    b.wall("wall_east", 0.0, d, w, True, [], wall_a)
    b.wall("wall_living_kitchen", WALL_T / 2, ys, xs, True, [doors[0].y], wall_b)
    b.wall("wall_row", WALL_T / 2, w - WALL_T / 2, ys, False, [doors[1].x], wall_a)
    b.wall("wall_bedroom_hall", ys, d, xt1, True, [doors[2].y], wall_b)
    b.wall("wall_hall_study", ys, d, xt2, True, [doors[3].y], wall_a)
    floors = {
        "living": ("wood", 1.5),
        "kitchen": ("tiles", 0.9),
        "bedroom": ("fabric", 1.0),
        "hall": ("wood", 1.2),
        "study": ("wood", 1.4),
    }
    for r in (living, kitchen, bedroom, hall, study):
        kind, tile = floors[r.name]
        b.block(
            f"floor_{r.name}",
            (r.x1 - r.x0, r.y1 - r.y0, 0.02),
            (r.centre[0], r.centre[1], -0.01),
            f"floor_{r.name}",
            kind,
            tile,
        )
    b.block("ceiling", (w, d, 0.02), (w / 2, d / 2, WALL_H + 0.01), "ceiling", "paint", 2.0)

    t = WALL_T / 2
    # living room
    b.block("sofa_seat", (2.0, 0.9, 0.45), (1.8, t + 0.45, 0.225), "sofa", "fabric", 0.8)
    b.block("sofa_back", (2.0, 0.2, 0.85), (1.8, t + 0.1, 0.425), "sofa", "fabric", 0.8)
    for x in (0.85, 2.75):
        b.block(f"sofa_arm_{x}", (0.15, 0.9, 0.62), (x, t + 0.45, 0.31), "sofa", "fabric", 0.8)
    b.counter("sideboard", 3.3, t, 5.0, t + 0.45, 0.6, (0.0, 1.0))
    b.bookcase("bookcase_living_a", t, 1.1, t + 0.35, 2.0, (1.0, 0.0))
    b.bookcase("bookcase_living_b", t, 2.3, t + 0.35, 3.2, (1.0, 0.0))
    b.table("dining_table", 0.6, ys - t - 0.8, 1.8, ys - t, 0.75, (0.0, -1.0))
    b.block("chair_living", (0.42, 0.42, 0.46), (2.2, ys - t - 0.5, 0.23), "chair", "laminate")
    living.viewpoints = [(1.7, 2.5), (3.9, 1.6)]
    # kitchen
    b.counter("counter_south", xs + 0.6, t, w - t, t + 0.6, 0.9, (0.0, 1.0))
    b.counter("counter_east", w - t - 0.6, t + 0.6, w - t, t + 2.2, 0.9, (-1.0, 0.0))
    b.block(
        "upper_cabinets",
        (w - t - xs - 1.0, 0.35, 0.65),
        ((xs + 1.0 + w - t) / 2, t + 0.175, 1.8),
        "cabinet_upper",
        "laminate",
    )
    b.table("kitchen_table", xs + 1.0, ys - t - 0.75, xs + 2.0, ys - t, 0.75, (0.0, -1.0))
    b.bookcase("pantry_shelf", w - t - 1.3, ys - t - 0.35, w - t - 0.4, ys - t, (0.0, -1.0))
    kitchen.viewpoints = [(w - 1.75, 1.65)]
    # bedroom
    b.block("bed", (2.0, 1.4, 0.5), (t + 1.0, ys + 1.3, 0.25), "bedding", "fabric", 1.0)
    b.block("headboard", (0.08, 1.5, 1.0), (t + 0.04, ys + 1.3, 0.5), "headboard", "laminate")
    b.counter("nightstand", t, ys + 2.1, t + 0.45, ys + 2.55, 0.55, (1.0, 0.0))
    b.counter("dresser", 2.2, ys + t, 3.4, ys + t + 0.5, 0.85, (0.0, 1.0))
    b.bookcase("bookcase_bedroom", 2.4, d - t - 0.35, 3.3, d - t, (0.0, -1.0))
    bedroom.viewpoints = [(xt1 - 1.05, ys + 1.45)]
    # hall
    b.table("console_table", xt1 + 0.35, d - t - 0.35, xt2 - 0.35, d - t, 0.8, (0.0, -1.0))
    hall.viewpoints = [((xt1 + xt2) / 2, ys + 1.2)]
    # study
    b.table("desk", xt2 + 0.4, d - t - 0.65, xt2 + 1.8, d - t, 0.75, (0.0, -1.0))
    b.block("desk_chair", (0.45, 0.45, 0.5), (xt2 + 1.1, d - t - 1.0, 0.25), "chair", "laminate")
    b.bookcase("bookcase_study_a", w - t - 0.35, ys + 0.35, w - t, ys + 1.25, (-1.0, 0.0))
    b.bookcase("bookcase_study_b", w - t - 1.35, d - t - 0.35, w - t - 0.45, d - t, (0.0, -1.0))
    b.table("side_table", xt2 + 1.6, ys + t, xt2 + 2.15, ys + t + 0.5, 0.6, (0.0, 1.0))
    study.viewpoints = [(xt2 + 2.0, ys + 1.5)]

    rooms = [living, kitchen, hall, bedroom, study]
    lights = [(r.centre[0], r.centre[1], WALL_H - 0.1) for r in rooms]
    return Layout(rooms, doors, b.parts, b.surfaces, b.materials, lights)
