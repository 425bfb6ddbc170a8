"""Object instances: class mix, near-duplicate shapes, targets, and non-touching placement.

Objects stand on the layout's support surfaces with a few centimetres between their footprints
so that every instance is physically separate (segmentable from depth).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from tasks.world.assets import Asset
from tasks.world.layout import Surface
from tasks.world.object_shapes import CLASSES, Params, make_shape, sample_params
from tasks.world.shapes import Mesh, rot_y, rot_z, translation
from tasks.world.textures import object_texture

F64 = NDArray[np.float64]
U8 = NDArray[np.uint8]


@dataclass
class WorldObject:
    id: int
    name: str
    cls: str
    source: str  # "procedural" or "scan:<folder name>"
    shape_key: str  # objects sharing it have the same geometry (near-duplicates)
    mesh: Mesh  # object frame: resting on z = 0, centred in x/y
    texture: U8
    pose: F64  # world_T_object
    surface: str
    is_target: bool = False

    @property
    def extents(self) -> F64:
        return self.mesh.extents

    @property
    def centre_world(self) -> F64:
        c = np.array([0.0, 0.0, self.extents[2] / 2, 1.0])
        return np.asarray(self.pose @ c, dtype=np.float64)[:3]


def _rest(mesh: Mesh) -> Mesh:
    v = mesh.vertices
    lo, hi = v.min(0), v.max(0)
    return Mesh(v - [(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]], mesh.triangles, mesh.uvs)


@dataclass
class _Spec:
    cls: str
    params: Params | None
    shape_key: str
    asset: Asset | None


def _specs(n_objects: int, assets: list[Asset], rng: np.random.Generator) -> list[_Spec]:
    specs = [_Spec(a.cls, None, f"scan:{a.name}", a) for a in assets]
    n_proc = n_objects - len(specs)
    classes = [CLASSES[i % len(CLASSES)] for i in range(n_proc)]
    shapes: dict[str, list[tuple[str, Params]]] = {c: [] for c in CLASSES}
    for k, cls in enumerate(classes):
        pool = shapes[cls]
        if pool and rng.random() < 0.25:  # near-duplicate: reuse a shape, new texture
            key, params = pool[int(rng.integers(len(pool)))]
        else:
            key, params = f"{cls}_shape{k:03d}", sample_params(cls, rng)
            pool.append((key, params))
        specs.append(_Spec(cls, params, key, None))
    return specs


def place_objects(
    surfaces: list[Surface],
    n_objects: int,
    assets: list[Asset],
    rng: np.random.Generator,
    texture_size: int,
) -> list[WorldObject]:
    specs = _specs(n_objects, assets, rng)
    placed: dict[str, list[tuple[float, float, float]]] = {s.name: [] for s in surfaces}
    area = np.array([s.area for s in surfaces])
    objects: list[WorldObject] = []
    for idx, spec in enumerate(specs):
        if spec.asset is not None:
            base, texture = spec.asset.mesh, spec.asset.texture
        else:
            assert spec.params is not None
            base = make_shape(spec.cls, spec.params)
            texture = object_texture(spec.cls, spec.params, rng, texture_size)
        pose = _try_place(spec, base, surfaces, placed, area, rng)
        if pose is None:
            continue
        mesh, world, surface = pose
        name = f"{spec.asset.name}" if spec.asset is not None else f"{spec.cls}_{idx:03d}"
        source = f"scan:{spec.asset.name}" if spec.asset is not None else "procedural"
        objects.append(
            WorldObject(
                len(objects),
                name,
                spec.cls,
                source,
                spec.shape_key,
                mesh,
                texture,
                world,
                surface.name,
            )
        )
    return objects


def _try_place(
    spec: _Spec,
    base: Mesh,
    surfaces: list[Surface],
    placed: dict[str, list[tuple[float, float, float]]],
    area: F64,
    rng: np.random.Generator,
) -> tuple[Mesh, F64, Surface] | None:
    for _ in range(40):
        si = int(rng.choice(len(surfaces), p=area / area.sum()))
        s = surfaces[si]
        mesh = base
        if spec.cls == "book" and s.kind != "shelf":
            mesh = base.transformed(rot_y(-np.pi / 2))  # books lie flat, cover up, off shelves
        mesh = _rest(mesh)
        height = float(mesh.extents[2])
        if height > s.clearance - 0.03:
            continue
        radius = float(np.hypot(mesh.vertices[:, 0], mesh.vertices[:, 1]).max())
        front_yaw = float(np.arctan2(s.front[1], s.front[0]))
        if spec.cls == "book" and s.kind == "shelf":
            yaw = front_yaw - np.pi / 2 + rng.normal(0, 0.1)  # spine (+y) faces the room
        elif spec.cls in ("doll", "toy"):
            yaw = front_yaw + rng.normal(0, 0.4)  # face (+x) towards the room
        else:
            yaw = rng.uniform(-np.pi, np.pi)
        for _ in range(25):
            margin = radius + 0.015
            if s.x1 - s.x0 < 2 * margin or s.y1 - s.y0 < 2 * margin:
                break
            x = rng.uniform(s.x0 + margin, s.x1 - margin)
            y = rng.uniform(s.y0 + margin, s.y1 - margin)
            gap = rng.uniform(0.03, 0.06)
            if all(np.hypot(x - px, y - py) >= radius + pr + gap for px, py, pr in placed[s.name]):
                placed[s.name].append((x, y, radius))
                world = translation(x, y, s.z) @ rot_z(yaw)
                return mesh, world, s
    return None


def choose_targets(
    objects: list[WorldObject],
    crop_views: NDArray[np.int64],
    n_targets: int,
    min_views: int,
    rng: np.random.Generator,
) -> None:
    """Mark targets: first one per procedural class, then others (scans included), each drawn
    from the better-shown half of its candidates. crop_views: per object, the frames that show
    it at crop size; an object with fewer than min_views could give no crops to retrieve, so it
    is never a target (a class without candidates gets none)."""
    chosen: list[int] = []

    def draw(pool: list[int]) -> None:
        pool = [i for i in pool if i not in chosen and crop_views[i] >= min_views]
        if not pool or len(chosen) >= n_targets:
            return
        cut = float(np.median(crop_views[pool]))
        good = [i for i in pool if crop_views[i] >= cut]
        chosen.append(good[int(rng.integers(len(good)))])

    for cls in CLASSES:
        draw([o.id for o in objects if o.cls == cls])
    while len(chosen) < n_targets:
        before = len(chosen)
        draw([o.id for o in objects])
        if len(chosen) == before:
            break
    for i in chosen:
        objects[i].is_target = True
