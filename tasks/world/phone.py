"""Phone photos of the targets: training shots in studio-like settings and in-place queries.

Photos are sharp and well exposed (auto exposure, mild noise, high JPEG quality). Portrait
shots are stored the way phones store them: landscape pixels plus EXIF Orientation 6.
"""

from __future__ import annotations

import io
from dataclasses import dataclass, field

import cv2
import numpy as np
from numpy.typing import NDArray
from PIL import Image

from tasks.world.camera_effects import add_sensor_noise, to_uint8
from tasks.world.config import WorldConfig
from tasks.world.placement import WorldObject
from tasks.world.render import Atlas, Geometry, LightZone, Renderer, intrinsics
from tasks.world.shapes import box
from tasks.world.textures import surface_texture

F32 = NDArray[np.float32]
F64 = NDArray[np.float64]
U8 = NDArray[np.uint8]

EXIF_ORIENTATION = 0x0112
EYE_HEIGHT_M = {"standing": 1.45, "crouching": 0.95}  # phone height above the floor
RENDER_SCALE = 0.625  # render 800x600 and upsample to 1280x960: still sharp, 2.5x less work


@dataclass
class PhotoSpec:
    object_id: int
    kind: str  # train | query
    index: int
    world_t_camera: F64  # world frame (query) or studio frame with the object at the origin
    portrait: bool
    studio_seed: int = 0
    meta: dict[str, float | str] = field(default_factory=dict)


def look_at(eye: F64, target: F64, roll: float = 0.0) -> F64:
    """Camera-to-world pose (optical axes: z forward, x right, y down) looking at target."""
    fwd = target - eye
    fwd = fwd / np.linalg.norm(fwd)
    right = np.cross(fwd, [0.0, 0.0, 1.0])
    if np.linalg.norm(right) < 1e-6:
        right = np.array([1.0, 0.0, 0.0])
    right /= np.linalg.norm(right)
    down = np.cross(fwd, right)
    c, s = np.cos(roll), np.sin(roll)
    r, d = c * right + s * down, -s * right + c * down
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = r, d, fwd, eye
    return m


def phone_intrinsics(cfg: WorldConfig, width: int, height: int) -> F64:
    f = (
        (width / 2) / np.tan(np.deg2rad(cfg.phone_hfov_deg) / 2)
        if width >= height
        else ((height / 2) / np.tan(np.deg2rad(cfg.phone_hfov_deg) / 2))
    )
    return intrinsics(f, f, width / 2, height / 2)


def _distance(obj: WorldObject) -> float:
    return float(max(0.40, 1.7 * obj.extents.max()))


def _elevation_deg(centre: F64, height: str, dist: float) -> float:
    """Look down (or up) from the photographer's eye height, within what a hand can reach."""
    return float(
        np.rad2deg(np.arcsin(np.clip((EYE_HEIGHT_M[height] - centre[2]) / dist, -0.5, 0.85)))
    )


def _eye(centre: F64, az: float, elev_deg: float, dist: float) -> F64:
    e = np.deg2rad(elev_deg)
    return np.asarray(
        centre + dist * np.array([np.cos(e) * np.cos(az), np.cos(e) * np.sin(az), np.sin(e)]),
        dtype=np.float64,
    )


def _views_ok(renderer: Renderer, obj: WorldObject, eyes: F64) -> NDArray[np.bool_]:
    """The phone is in free space (nothing within 6 cm) and sees the object's centre."""
    centre = obj.centre_world
    hits = renderer.cast(eyes.astype(np.float32), (centre - eyes).astype(np.float32))
    first = renderer.object_of_geometry[
        np.where(np.isfinite(hits["t_hit"]), hits["geometry_ids"].astype(np.int64), -1)
    ]
    axes = np.concatenate([np.eye(3), -np.eye(3)]).astype(np.float32)
    around = renderer.cast(np.repeat(eyes, 6, 0).astype(np.float32), np.tile(axes, (len(eyes), 1)))
    clear = around["t_hit"].reshape(-1, 6).min(1) > 0.06
    return np.asarray((first == obj.id) & clear)


def plan_views(
    renderer: Renderer, obj: WorldObject, heights: tuple[str, ...], candidates: int = 72
) -> tuple[F64, dict[str, F64]]:
    """Azimuths a person could shoot from, with an elevation per height for each.

    The elevation starts at the eye height's natural one and, where a shelf board or wall is
    in the way, moves away from it in 15 deg steps (the photographer bends or reaches up).
    nan: no view."""
    centre, dist = obj.centre_world, _distance(obj)
    az = np.linspace(0, 2 * np.pi, candidates, endpoint=False)
    chosen: dict[str, F64] = {}
    for h in heights:
        elev = np.full(candidates, np.nan)
        start = _elevation_deg(centre, h, dist)
        steps = sorted(range(-4, 5), key=lambda k: (abs(k), k))  # 0, -1, 1, -2, 2, ...
        for e in (start + 15 * k for k in steps):
            todo = np.isnan(elev)
            if not todo.any():
                break
            if not -35 <= e <= 70:
                continue
            eyes = np.stack([_eye(centre, a, e, dist) for a in az[todo]])
            elev[np.flatnonzero(todo)[_views_ok(renderer, obj, eyes)]] = e
        chosen[h] = elev
    return az, chosen


def query_specs(
    renderer: Renderer, obj: WorldObject, cfg: WorldConfig, rng: np.random.Generator
) -> list[PhotoSpec]:
    az, elevations = plan_views(renderer, obj, cfg.query_heights)
    free = np.flatnonzero(np.all([~np.isnan(e) for e in elevations.values()], axis=0))
    n = cfg.query_azimuths
    if len(free) == len(az):
        offset = int(rng.integers(len(az)))
        picks = [(offset + round(i * len(az) / n)) % len(az) for i in range(n)]
    elif len(free):  # spread over the open side (e.g. the front of a shelf)
        picks = [int(free[round(q)]) for q in np.linspace(0, len(free) - 1, n)]
    else:  # hemmed in on all sides: every photo from one random side, level
        picks = [int(rng.integers(len(az)))] * n
    specs: list[PhotoSpec] = []
    for k in picks:
        for h in cfg.query_heights:
            base_elev = elevations[h][k]
            if np.isnan(base_elev):
                base_elev = 0.0
            for _ in range(cfg.query_repeats):
                a = az[k] + np.deg2rad(rng.uniform(-3, 3))
                dist = _distance(obj) + rng.uniform(-0.03, 0.03)
                elev = float(base_elev + rng.uniform(-3, 3))
                target = obj.centre_world + rng.normal(0, 0.01, 3)
                pose = look_at(
                    _eye(obj.centre_world, a, elev, dist), target, np.deg2rad(rng.normal(0, 3))
                )
                meta: dict[str, float | str] = {
                    "height": h,
                    "azimuth_deg": float(np.rad2deg(a) % 360),
                    "elevation_deg": elev,
                    "distance_m": dist,
                }
                portrait = bool(rng.random() < 0.3)
                specs.append(PhotoSpec(obj.id, "query", len(specs), pose, portrait, meta=meta))
    return specs


def train_specs(
    obj: WorldObject, cfg: WorldConfig, rng: np.random.Generator, seed: int
) -> list[PhotoSpec]:
    specs = []
    centre = np.array([0.0, 0.0, obj.extents[2] / 2])
    for i in range(cfg.train_photos):
        az = rng.uniform(0, 2 * np.pi)
        elev = rng.uniform(10, 60)
        dist = max(0.25, 1.5 * float(obj.extents.max())) * rng.uniform(0.9, 1.3)
        pose = look_at(
            _eye(centre, az, elev, dist),
            centre + rng.normal(0, 0.01, 3),
            np.deg2rad(rng.normal(0, 4)),
        )
        specs.append(
            PhotoSpec(
                obj.id,
                "train",
                i,
                pose,
                bool(rng.random() < 0.3),
                studio_seed=int(rng.integers(2**31)) + seed,
                meta={
                    "azimuth_deg": float(np.rad2deg(az)),
                    "elevation_deg": elev,
                    "distance_m": dist,
                },
            )
        )
    return specs


def studio_renderer(obj: WorldObject, spec: PhotoSpec, texture_size: int) -> Renderer:
    """The object alone on a fresh surface in front of a fresh backdrop, under new lighting."""
    rng = np.random.default_rng(spec.studio_seed)
    cam = spec.world_t_camera[:3, 3]
    away = -cam[:2] / (np.linalg.norm(cam[:2]) + 1e-9)
    back = float(rng.uniform(0.5, 1.2))
    yaw = float(np.arctan2(away[1], away[0]))
    floor = box((4.0, 4.0, 0.02), (0.0, 0.0, -0.01), tile=float(rng.uniform(0.4, 1.2)))
    wall = box((0.02, 4.0, 3.0), (0.0, 0.0, 1.5), tile=float(rng.uniform(0.5, 1.5)))
    c, s = np.cos(yaw), np.sin(yaw)
    place = np.array(
        [[c, -s, 0, away[0] * back], [s, c, 0, away[1] * back], [0, 0, 1, 0], [0, 0, 0, 1.0]]
    )
    kinds = ["wood", "tiles", "fabric", "laminate", "paint", "poster"]
    textures = np.stack(
        [
            surface_texture(str(rng.choice(kinds[:4])), rng, texture_size),
            surface_texture(str(rng.choice(kinds[2:])), rng, texture_size),
            cv2.resize(obj.texture, (texture_size, texture_size), interpolation=cv2.INTER_AREA),
        ]
    )
    geoms = [
        Geometry(floor, 0, -1),
        Geometry(wall.transformed(place), 1, -1),
        Geometry(obj.mesh, 2, obj.id),
    ]
    light_az = np.arctan2(cam[1], cam[0]) + rng.uniform(-1.2, 1.2)  # from the camera's side
    light = (float(np.cos(light_az)), float(np.sin(light_az)), float(rng.uniform(1.0, 2.2)))
    tint = tuple(float(x) for x in np.exp(rng.normal(0, 0.06, 3)))
    zone = LightZone(
        -10, -10, 10, 10, light, float(rng.uniform(1.0, 1.8)), (tint[0], tint[1], tint[2])
    )
    return Renderer(geoms, Atlas(textures), [zone], float(rng.uniform(0.25, 0.45)), threads=1)


def photo_pixels(
    renderer: Renderer, spec: PhotoSpec, cfg: WorldConfig, rng: np.random.Generator
) -> U8:
    """Upright image as the photographer saw it (portrait: taller than wide)."""
    w, h = (
        (cfg.phone_height, cfg.phone_width)
        if spec.portrait
        else (cfg.phone_width, cfg.phone_height)
    )
    rw, rh = int(w * RENDER_SCALE), int(h * RENDER_SCALE)
    out = renderer.render(
        phone_intrinsics(cfg, rw, rh), spec.world_t_camera, rw, rh, shadows=True, bilinear=True
    )
    rgb = out.rgb
    centre = rgb[rh // 4 : 3 * rh // 4, rw // 4 : 3 * rw // 4]
    rgb = rgb * np.float32(0.5 / max(float(np.median(centre)), 0.05))  # phone auto exposure
    rgb = add_sensor_noise(rgb, rng, shot=0.002, read=0.004)
    img = cv2.resize(to_uint8(rgb), (w, h), interpolation=cv2.INTER_CUBIC)
    return np.asarray(img, dtype=np.uint8)


def encode_photo(upright: U8, portrait: bool, quality: int) -> bytes:
    """JPEG bytes; portrait photos keep landscape pixels and an EXIF Orientation of 6."""
    if portrait:
        stored = Image.fromarray(np.ascontiguousarray(np.rot90(upright, 1)))
        exif = stored.getexif()
        exif[EXIF_ORIENTATION] = 6  # viewer rotates 90 deg clockwise to show it upright
    else:
        stored = Image.fromarray(upright)
        exif = stored.getexif()
        exif[EXIF_ORIENTATION] = 1
    buf = io.BytesIO()
    stored.save(buf, format="JPEG", quality=quality, exif=exif)
    return buf.getvalue()
