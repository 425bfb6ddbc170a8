"""The assembled world: layout, placed objects, texture atlas and the renderer inputs."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from tasks.world.assets import Asset
from tasks.world.layout import Layout, build_layout
from tasks.world.placement import WorldObject, place_objects
from tasks.world.render import Atlas, Geometry, LightZone, Renderer
from tasks.world.textures import surface_texture

U8 = NDArray[np.uint8]

AMBIENT = 0.32


@dataclass
class World:
    layout: Layout
    objects: list[WorldObject]
    atlas: Atlas
    geometries: list[Geometry]
    zones: list[LightZone]

    def renderer(self, threads: int = 0) -> Renderer:
        return Renderer(self.geometries, self.atlas, self.zones, AMBIENT, threads)

    @property
    def targets(self) -> list[WorldObject]:
        return [o for o in self.objects if o.is_target]


def build_world(seed: int, n_objects: int, assets: list[Asset], texture_size: int) -> World:
    """Layout, objects and textures; targets are chosen later, once visibility is known."""
    layout = build_layout(np.random.default_rng([seed, 1]))
    objects = place_objects(
        layout.surfaces, n_objects, assets, np.random.default_rng([seed, 2]), texture_size
    )
    tex_rng = np.random.default_rng([seed, 3])
    textures: list[U8] = []
    material_index: dict[str, int] = {}
    for name in sorted(layout.materials):
        kind, _ = layout.materials[name]
        material_index[name] = len(textures)
        textures.append(surface_texture(kind, tex_rng, texture_size))
    geometries = [Geometry(p.mesh, material_index[p.material], -1) for p in layout.parts]
    for o in objects:
        geometries.append(Geometry(o.mesh.transformed(o.pose), len(textures), o.id))
        textures.append(o.texture)
    zones = [
        LightZone(r.x0, r.y0, r.x1, r.y1, light, 1.0 + 0.04 * r.area)
        for r, light in zip(layout.rooms, layout.lights, strict=True)
    ]
    return World(layout, objects, Atlas(np.stack(textures)), geometries, zones)
