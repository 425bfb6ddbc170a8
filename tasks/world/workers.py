"""Rendering jobs run in forked worker processes, each with its own ray-casting scene.

The context is a module global set before the pool forks, so the world (texture atlas
included) is shared copy-on-write instead of pickled. Every job seeds its own RNG from the
world seed and the job's index, so results do not depend on which worker runs what.
"""

from __future__ import annotations

import multiprocessing as mp
import os
from collections.abc import Iterator
from dataclasses import dataclass
from multiprocessing.pool import Pool

import numpy as np
from numpy.typing import NDArray

from tasks.world.config import CameraEffects, WorldConfig
from tasks.world.ground_truth import encode_mask
from tasks.world.phone import (
    PhotoSpec,
    encode_photo,
    photo_pixels,
    query_specs,
    studio_renderer,
    train_specs,
)
from tasks.world.render import Renderer
from tasks.world.robot_camera import RobotCamera
from tasks.world.scene import World

F64 = NDArray[np.float64]


@dataclass
class Context:
    world: World
    cfg: WorldConfig
    effects: CameraEffects
    camera: RobotCamera
    seed: int


@dataclass
class FrameResult:
    index: int
    image: bytes  # JPEG when the jpeg effect is on, else raw rgb8 bytes
    depth_mm: NDArray[np.uint16]
    mask_png: bytes
    counts: NDArray[np.int64]
    world_t_camera: F64


@dataclass
class PhotoResult:
    spec: PhotoSpec
    jpeg: bytes


_CONTEXT: Context | None = None
_RENDERER: Renderer | None = None


def _init(threads: int) -> None:
    global _RENDERER
    assert _CONTEXT is not None
    _RENDERER = _CONTEXT.world.renderer(threads)


def _frame(index: int) -> FrameResult:
    assert _CONTEXT is not None and _RENDERER is not None
    ctx = _CONTEXT
    f = ctx.camera.render(_RENDERER, index, len(ctx.world.objects))
    image = f.jpeg if f.jpeg is not None else f.rgb.tobytes()
    return FrameResult(
        index, image, f.depth_mm, encode_mask(f.instance), f.pixel_counts, f.world_t_camera
    )


def _photos(job: tuple[str, int]) -> list[PhotoResult]:
    assert _CONTEXT is not None and _RENDERER is not None
    ctx = _CONTEXT
    kind, object_id = job
    obj = ctx.world.objects[object_id]
    rng = np.random.default_rng([ctx.seed, 30 if kind == "query" else 31, object_id])
    out = []
    if kind == "query":
        for spec in query_specs(_RENDERER, obj, ctx.cfg, rng):
            img = photo_pixels(_RENDERER, spec, ctx.cfg, rng)
            out.append(
                PhotoResult(spec, encode_photo(img, spec.portrait, ctx.cfg.phone_jpeg_quality))
            )
    else:
        for spec in train_specs(obj, ctx.cfg, rng, ctx.seed):
            studio = studio_renderer(obj, spec, ctx.cfg.texture_size)
            img = photo_pixels(studio, spec, ctx.cfg, rng)
            out.append(
                PhotoResult(spec, encode_photo(img, spec.portrait, ctx.cfg.phone_jpeg_quality))
            )
    return out


def _crop_size_views(n_frames: int) -> NDArray[np.int64]:
    assert _CONTEXT is not None and _RENDERER is not None
    return _CONTEXT.camera.crop_size_views(_RENDERER, n_frames, len(_CONTEXT.world.objects))


def worker_count() -> int:
    return max(1, min(len(os.sched_getaffinity(0)), 4))


class RenderPool:
    """Frames and photos rendered in parallel, handed back in submission order."""

    def __init__(self, ctx: Context) -> None:
        global _CONTEXT
        _CONTEXT = ctx
        n = worker_count()
        self.pool: Pool = mp.get_context("fork").Pool(n, _init, (1 if n > 1 else 0,))

    def crop_size_views(self, n_frames: int) -> NDArray[np.int64]:
        result: NDArray[np.int64] = self.pool.apply(_crop_size_views, (n_frames,))
        return result

    def frames(self, n: int) -> Iterator[FrameResult]:
        return self.pool.imap(_frame, range(n))

    def photos(self, jobs: list[tuple[str, int]]) -> Iterator[list[PhotoResult]]:
        return self.pool.imap(_photos, jobs)

    def close(self) -> None:
        self.pool.close()
        self.pool.join()
