"""Generated textures: label designs, stripes, text, patterns and noise (nothing downloaded).

Textures are uint8 RGB squares; texture coordinate v = 1 is the top image row.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from tasks.world.object_shapes import BOOK_FACES, QUADRANTS, Params

U8 = NDArray[np.uint8]
F32 = NDArray[np.float32]

_SYLLABLES = (
    "ka",
    "lo",
    "mi",
    "ra",
    "ve",
    "to",
    "su",
    "ne",
    "po",
    "li",
    "da",
    "zo",
    "fi",
    "ru",
    "be",
    "qu",
    "xa",
    "ni",
    "mo",
    "te",
)


def word(rng: np.random.Generator, syllables: int | None = None) -> str:
    n = int(rng.integers(2, 4)) if syllables is None else syllables
    return "".join(str(s) for s in rng.choice(_SYLLABLES, n)).upper()


def colour(
    rng: np.random.Generator,
    sat: tuple[float, float] = (0.4, 1.0),
    val: tuple[float, float] = (0.3, 1.0),
) -> F32:
    hsv = np.array(
        [[[rng.uniform(0, 180), rng.uniform(*sat) * 255, rng.uniform(*val) * 255]]],
        dtype=np.float32,
    )
    rgb = cv2.cvtColor(hsv.astype(np.uint8), cv2.COLOR_HSV2RGB)
    return np.asarray(rgb[0, 0], dtype=np.float32)


def smooth_noise(rng: np.random.Generator, size: int, cells: int) -> F32:
    """Value noise in [0, 1] with about `cells` features across the texture."""
    grid = rng.random((cells + 1, cells + 1)).astype(np.float32)
    return np.asarray(cv2.resize(grid, (size, size), interpolation=cv2.INTER_CUBIC), np.float32)


def fractal_noise(rng: np.random.Generator, size: int, octaves: int = 4, base: int = 4) -> F32:
    out = np.zeros((size, size), np.float32)
    amp, total = 1.0, 0.0
    for o in range(octaves):
        out += amp * smooth_noise(rng, size, base * 2**o)
        total += amp
        amp *= 0.5
    return out / total


def _rows(size: int, v0: float, v1: float) -> slice:
    return slice(round((1 - v1) * size), round((1 - v0) * size))


def _cols(size: int, u0: float, u1: float) -> slice:
    return slice(round(u0 * size), round(u1 * size))


def _put_text(
    img: U8,
    text: str,
    org: tuple[int, int],
    scale: float,
    rgb: F32,
    thick: int,
    rng: np.random.Generator,
) -> None:
    font = int(
        rng.choice(
            [
                cv2.FONT_HERSHEY_SIMPLEX,
                cv2.FONT_HERSHEY_DUPLEX,
                cv2.FONT_HERSHEY_TRIPLEX,
                cv2.FONT_HERSHEY_COMPLEX,
            ]
        )
    )
    c = tuple(int(x) for x in rgb)
    cv2.putText(img, text, org, font, scale, c, thick, cv2.LINE_AA)


def _pattern(rng: np.random.Generator, w: int, h: int, a: F32, b: F32) -> U8:
    """A random decorative pattern: stripes, checks, dots, waves or noise."""
    kind = int(rng.integers(0, 5))
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    period = float(rng.uniform(10, 40))
    if kind == 0:
        ang = rng.uniform(0, np.pi)
        m = (np.sin((xx * np.cos(ang) + yy * np.sin(ang)) * 2 * np.pi / period) > 0).astype(
            np.float32
        )
    elif kind == 1:
        m = ((xx // period + yy // period) % 2).astype(np.float32)
    elif kind == 2:
        m = (
            ((xx % period) - period / 2) ** 2 + ((yy % period) - period / 2) ** 2
            < (period * 0.3) ** 2
        ).astype(np.float32)
    elif kind == 3:
        m = 0.5 + 0.5 * np.sin(xx * 2 * np.pi / period + 3 * np.sin(yy * 2 * np.pi / (period * 3)))
    else:
        m = cv2.resize(fractal_noise(rng, 256, 3, 3), (w, h))
    out = a[None, None] * (1 - m[..., None]) + b[None, None] * m[..., None]
    return np.asarray(np.clip(out, 0, 255), dtype=np.uint8)


def _grain(img: U8, rng: np.random.Generator, amount: float = 6.0) -> U8:
    n = rng.normal(0, amount, img.shape[:2]).astype(np.float32)[..., None]
    return np.asarray(np.clip(img.astype(np.float32) + n, 0, 255), dtype=np.uint8)


def _label(rng: np.random.Generator, w: int, h: int) -> U8:
    """A product label: background pattern, a banner band, a brand word and small print."""
    bg, fg, ink = colour(rng), colour(rng), colour(rng, val=(0.0, 0.35))
    lab = _pattern(rng, w, h, bg, fg) if rng.random() < 0.6 else np.full((h, w, 3), bg, np.uint8)
    band_y = int(h * rng.uniform(0.3, 0.55))
    band_h = int(h * rng.uniform(0.2, 0.35))
    lab[band_y : band_y + band_h] = colour(rng, val=(0.7, 1.0))
    _put_text(
        lab,
        word(rng),
        (int(w * rng.uniform(0.02, 0.2)), band_y + int(band_h * 0.75)),
        h / 130 * rng.uniform(0.7, 1.1),
        ink,
        max(1, h // 60),
        rng,
    )
    for k in range(int(rng.integers(1, 4))):
        _put_text(
            lab,
            word(rng, 2) + " " + word(rng, 1),
            (int(w * 0.05), int(h * (0.15 + 0.08 * k))),
            h / 500,
            ink,
            1,
            rng,
        )
    cx, cy = int(w * rng.uniform(0.6, 0.85)), int(h * rng.uniform(0.7, 0.9))
    cv2.circle(lab, (cx, cy), int(h * 0.08), tuple(int(x) for x in colour(rng)), -1, cv2.LINE_AA)
    return lab


def object_texture(cls: str, params: Params, rng: np.random.Generator, size: int) -> U8:
    painter = {
        "bottle": _bottle,
        "book": _book,
        "cup": _vessel,
        "bowl": _vessel,
        "can": _can,
        "doll": _doll,
        "toy": _toy,
    }[cls]
    return _grain(painter(params, rng, size), rng, 4.0)


def _bottle(p: Params, rng: np.random.Generator, s: int) -> U8:
    body = colour(rng, sat=(0.2, 0.9), val=(0.25, 0.9))
    img = np.empty((s, s, 3), np.uint8)
    img[:] = body
    shade = 0.85 + 0.15 * smooth_noise(rng, s, 3)[..., None]
    img = (img * shade).astype(np.uint8)
    v0, v1 = rng.uniform(0.15, 0.3), rng.uniform(0.5, 0.65)
    rows = _rows(s, v0, v1)
    img[rows] = _label(rng, s, rows.stop - rows.start)
    img[_rows(s, 0.9, 1.0)] = colour(rng)  # cap
    return img


def _can(p: Params, rng: np.random.Generator, s: int) -> U8:
    img = _label(rng, s, s)
    img[_rows(s, 0.95, 1.0)] = (190, 190, 195)
    img[_rows(s, 0.0, 0.06)] = (175, 175, 180)
    return img


def _vessel(p: Params, rng: np.random.Generator, s: int) -> U8:
    outer, inner = colour(rng, sat=(0.1, 0.9)), colour(rng, sat=(0.0, 0.3), val=(0.7, 1.0))
    img = np.empty((s, s, 3), np.uint8)
    img[_rows(s, 0.5, 1.0)] = inner
    out_rows = _rows(s, 0.0, 0.5)
    h = out_rows.stop - out_rows.start
    if rng.random() < 0.5:
        img[out_rows] = _pattern(rng, s, h, outer, colour(rng))
    else:
        img[out_rows] = outer
        if rng.random() < 0.6:
            _put_text(
                img,
                word(rng),
                (int(s * 0.1), out_rows.start + int(h * 0.6)),
                s / 260,
                colour(rng, val=(0.0, 0.5)),
                2,
                rng,
            )
    img[_rows(s, 0.46, 0.5)] = inner  # rim
    return img


def _book(p: Params, rng: np.random.Generator, s: int) -> U8:
    img = np.empty((s, s, 3), np.uint8)
    cover, accent, ink = colour(rng), colour(rng), colour(rng, val=(0.0, 0.4))
    title = word(rng)
    for face in ("+x", "-x"):
        u0, v0, u1, v1 = BOOK_FACES[face]
        rows, cols = _rows(s, v0, v1), _cols(s, u0, u1)
        w, h = cols.stop - cols.start, rows.stop - rows.start
        panel = (
            _pattern(rng, w, h, cover, accent)
            if rng.random() < 0.5
            else np.full((h, w, 3), cover, np.uint8)
        )
        if face == "+x":
            cv2.rectangle(
                panel,
                (8, int(h * 0.12)),
                (w - 8, int(h * 0.32)),
                tuple(int(x) for x in colour(rng, val=(0.8, 1.0))),
                -1,
            )
            _put_text(panel, title[:6], (12, int(h * 0.27)), w / 190, ink, 2, rng)
            _put_text(panel, word(rng, 2), (14, int(h * 0.9)), w / 400, ink, 1, rng)
        img[rows, cols] = panel
    u0, v0, u1, v1 = BOOK_FACES["+y"]
    rows, cols = _rows(s, v0, v1), _cols(s, u0, u1)
    spine = np.full((rows.stop - rows.start, cols.stop - cols.start, 3), accent, np.uint8)
    rot = np.ascontiguousarray(np.rot90(spine))
    _put_text(rot, title, (20, rot.shape[0] - 12), rot.shape[0] / 70, ink, 2, rng)
    img[rows, cols] = np.rot90(rot, -1)
    img[:, _cols(s, 0.96, 1.0)] = (235, 230, 215)  # pages
    return img


def _doll(p: Params, rng: np.random.Generator, s: int) -> U8:
    img = np.empty((s, s, 3), np.uint8)
    skin = np.array(colour(rng, sat=(0.2, 0.5), val=(0.55, 0.95)))
    skin[0] = max(skin[0], skin[1])
    for q, base in (("a", colour(rng)), ("b", colour(rng)), ("d", skin)):
        u0, v0, u1, v1 = QUADRANTS[q]
        rows, cols = _rows(s, v0, v1), _cols(s, u0, u1)
        h, w = rows.stop - rows.start, cols.stop - cols.start
        img[rows, cols] = _pattern(rng, w, h, base, colour(rng)) if q != "d" else base
    u0, v0, u1, v1 = QUADRANTS["c"]
    rows, cols = _rows(s, v0, v1), _cols(s, u0, u1)
    h, w = rows.stop - rows.start, cols.stop - cols.start
    head = np.full((h, w, 3), skin, np.uint8)
    head[: int(h * 0.35)] = colour(rng, sat=(0.3, 0.9), val=(0.1, 0.7))  # hair
    eye = tuple(int(x) for x in colour(rng, val=(0.0, 0.4)))
    for cx in (0.20, 0.30):  # the face looks along +x, which is u = 0.25 of the head strip
        cv2.circle(head, (int(w * cx), int(h * 0.5)), max(2, w // 40), eye, -1, cv2.LINE_AA)
    cv2.ellipse(
        head,
        (int(w * 0.25), int(h * 0.64)),
        (w // 25, h // 60),
        0,
        0,
        180,
        (170, 40, 50),
        2,
        cv2.LINE_AA,
    )
    img[rows, cols] = head
    return img


def _toy(p: Params, rng: np.random.Generator, s: int) -> U8:
    img = np.empty((s, s, 3), np.uint8)
    for q in QUADRANTS.values():
        rows, cols = _rows(s, q[1], q[3]), _cols(s, q[0], q[2])
        h, w = rows.stop - rows.start, cols.stop - cols.start
        a = colour(rng, sat=(0.7, 1.0), val=(0.6, 1.0))
        panel = (
            _pattern(rng, w, h, a, colour(rng))
            if rng.random() < 0.5
            else np.full((h, w, 3), a, np.uint8)
        )
        if rng.random() < 0.5:
            _put_text(
                panel,
                word(rng, 1)[0],
                (w // 4, int(h * 0.75)),
                w / 60,
                colour(rng, val=(0.0, 0.5)),
                6,
                rng,
            )
        img[rows, cols] = panel
    return img


def surface_texture(kind: str, rng: np.random.Generator, size: int) -> U8:
    """Room and furniture materials; each texture tiles (one repeat per `tile` metres)."""
    n = fractal_noise(rng, size, 4, 4)[..., None]
    if kind == "wood":
        base, dark = colour(rng, (0.4, 0.7), (0.45, 0.8)), colour(rng, (0.5, 0.8), (0.2, 0.45))
        base[:] = base[[0, 1, 2]] if base[0] > base[2] else base[[2, 1, 0]]
        dark[:] = dark[[0, 1, 2]] if dark[0] > dark[2] else dark[[2, 1, 0]]
        yy = np.mgrid[0:size, 0:size][0].astype(np.float32)
        rings = 0.5 + 0.5 * np.sin(yy / size * 2 * np.pi * 12 + 8 * n[..., 0])
        m = (0.6 * rings + 0.4 * n[..., 0])[..., None]
        img = base * (1 - m) + dark * m
        planks = int(rng.integers(3, 7))
        for k in range(planks):
            img[:, k * size // planks : k * size // planks + 2] *= 0.6
    elif kind == "tiles":
        a = colour(rng, (0.0, 0.3), (0.6, 0.95))
        img = a * (0.9 + 0.1 * n)
        step = size // int(rng.integers(3, 6))
        img[::step] = img[::step] * 0.55
        img[:, ::step] = img[:, ::step] * 0.55
        img[1::step] = img[1::step] * 0.7
        img[:, 1::step] = img[:, 1::step] * 0.7
    elif kind == "paint":
        a = colour(rng, (0.05, 0.35), (0.65, 0.95))
        img = a * (0.93 + 0.07 * n)
    elif kind == "fabric":
        a, b = colour(rng, (0.3, 0.8), (0.3, 0.8)), colour(rng, (0.3, 0.8), (0.2, 0.6))
        img = _pattern(rng, size, size, a, b).astype(np.float32) * (0.85 + 0.15 * n)
        yy, xx = np.mgrid[0:size, 0:size]
        img *= (0.92 + 0.08 * ((xx + yy) % 4 < 2))[..., None]
    elif kind == "poster":
        poster = _pattern(rng, size, size, colour(rng), colour(rng))
        _put_text(
            poster, word(rng), (size // 8, size // 2), size / 120, colour(rng, val=(0, 0.3)), 4, rng
        )
        img = poster.astype(np.float32)
    else:  # "laminate": plain furniture boards
        a = colour(rng, (0.0, 0.4), (0.3, 0.95))
        img = a * (0.9 + 0.1 * n)
    return np.asarray(np.clip(img, 0, 255), dtype=np.uint8)
