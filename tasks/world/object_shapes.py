"""Procedural household objects: one shape generator per class, driven by sampled parameters.

Parameters are sampled separately from the mesh so that two instances can share a shape (a
near-duplicate pair) while getting different textures. Texture regions each class uses are
listed in REGIONS so textures.py can paint the right areas.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from tasks.world.shapes import (
    Mesh,
    box,
    cylinder,
    ellipsoid,
    lathe,
    merge,
    rot_x,
    translation,
    tube_arc,
)

CLASSES: tuple[str, ...] = ("bottle", "book", "cup", "can", "bowl", "doll", "toy")

Params = dict[str, Any]

# Texture sub-rectangles (u0, v0, u1, v1) shared by shapes and texture painters.
BOOK_FACES = {
    "+x": (0.0, 0.0, 0.42, 1.0),  # front cover
    "-x": (0.42, 0.0, 0.84, 1.0),  # back cover
    "+y": (0.84, 0.0, 0.96, 1.0),  # spine
    "-y": (0.96, 0.0, 1.0, 1.0),  # page edges
    "+z": (0.96, 0.0, 1.0, 1.0),
    "-z": (0.96, 0.0, 1.0, 1.0),
}
QUADRANTS = {
    "a": (0.0, 0.0, 0.5, 0.5),
    "b": (0.5, 0.0, 1.0, 0.5),
    "c": (0.0, 0.5, 0.5, 1.0),
    "d": (0.5, 0.5, 1.0, 1.0),
}


def sample_params(cls: str, rng: np.random.Generator) -> Params:
    u = rng.uniform
    if cls == "bottle":
        return {
            "h": u(0.20, 0.30),
            "r": u(0.028, 0.042),
            "shoulder": u(0.55, 0.72),
            "neck_r": u(0.010, 0.016),
            "round": bool(rng.random() < 0.5),
            "waist": u(0, 0.15),
        }
    if cls == "book":
        return {"h": u(0.16, 0.25), "w": u(0.11, 0.17), "t": u(0.02, 0.045)}
    if cls == "cup":
        return {
            "h": u(0.08, 0.105),
            "r": u(0.036, 0.046),
            "taper": u(0.0, 0.25),
            "handle": bool(rng.random() < 0.75),
        }
    if cls == "can":
        return {"h": u(0.095, 0.135), "r": u(0.030, 0.040)}
    if cls == "bowl":
        return {"r": u(0.065, 0.095), "h": u(0.05, 0.075), "foot": u(0.4, 0.6)}
    if cls == "doll":
        return {
            "h": u(0.16, 0.30),
            "dress": bool(rng.random() < 0.5),
            "girth": u(0.8, 1.2),
            "head": u(0.85, 1.15),
        }
    if cls == "toy":
        kind = str(rng.choice(["car", "duck", "blocks", "robot"]))
        return {"kind": kind, "s": u(0.8, 1.25), "parts": int(rng.integers(2, 4))}
    raise ValueError(f"unknown class {cls}")


def make_shape(cls: str, p: Params) -> Mesh:
    maker = {
        "bottle": _bottle,
        "book": _book,
        "cup": _cup,
        "can": _can,
        "bowl": _bowl,
        "doll": _doll,
        "toy": _toy,
    }[cls]
    return maker(p)


def _bottle(p: Params) -> Mesh:
    h, r, nr = p["h"], p["r"], p["neck_r"]
    zs = p["shoulder"] * h
    body_z = np.linspace(0.004, zs, 8)
    waist = 1 - p["waist"] * np.sin(np.linspace(0, np.pi, 8)) ** 2
    if p["round"]:
        a = np.linspace(0, np.pi / 2, 8)[1:]
        sh_r = nr + (r - nr) * np.cos(a)
        sh_z = zs + (0.83 * h - zs) * np.sin(a)
    else:
        sh_r = np.linspace(r, nr, 5)[1:]
        sh_z = np.linspace(zs, 0.83 * h, 5)[1:]
    radii = np.concatenate([[0.0, r * 0.93], r * waist, sh_r, [nr, nr * 1.15, nr * 1.15, 0.0]])
    heights = np.concatenate([[0.0, 0.0], body_z, sh_z, [0.90 * h, 0.90 * h, h, h]])
    return lathe(radii, heights, 40, v=heights / h)


def _book(p: Params) -> Mesh:
    return box((p["t"], p["w"], p["h"]), (0.0, 0.0, p["h"] / 2), face_uv=BOOK_FACES)


def _open_vessel(r_top: float, r_bot: float, h: float, wall: float, curve: float) -> Mesh:
    """Cup or bowl: outside up (texture v 0..0.5), rim, inside down (v 0.5..1)."""
    s = np.linspace(0, 1, 10)
    outer_r = r_bot + (r_top - r_bot) * (s ** (1 - curve))
    outer_z = h * s
    inner_r = np.maximum(outer_r[::-1] - wall, 0.0)
    inner_z = np.maximum(outer_z[::-1] - 0.0, wall)
    radii = np.concatenate([[0.0], outer_r, inner_r, [0.0]])
    heights = np.concatenate([[0.0], outer_z, inner_z, [wall]])
    v = np.concatenate([[0.0], 0.5 * s, 0.5 + 0.5 * s, [1.0]])
    return lathe(radii, heights, 40, v=v)


def _cup(p: Params) -> Mesh:
    h, r = p["h"], p["r"]
    body = _open_vessel(r, r * (1 - p["taper"]), h, 0.004, 0.0)
    if not p["handle"]:
        return body
    handle = tube_arc(h * 0.28, 0.006, -np.pi / 2, np.pi / 2)
    handle = handle.transformed(translation(r - 0.003, 0.0, h * 0.5)).uv_region(0.0, 0.55, 0.1, 0.6)
    return merge([body, handle])


def _can(p: Params) -> Mesh:
    h, r = p["h"], p["r"]
    radii = np.array([0.0, r * 0.85, r, r, r * 0.9, r * 0.9, 0.0])
    heights = np.array([0.0, 0.0, 0.008, h - 0.008, h, h - 0.003, h - 0.003])
    return lathe(radii, heights, 40, v=heights / h)


def _bowl(p: Params) -> Mesh:
    r, h = p["r"], p["h"]
    return _open_vessel(r, r * p["foot"], h, 0.005, 0.55)


def _doll(p: Params) -> Mesh:
    h, g = p["h"], p["girth"]
    head_r = 0.11 * h * p["head"]
    parts = []
    if p["dress"]:
        zs = np.array([0.0, 0.0, 0.02 * h, 0.45 * h, 0.5 * h, 0.5 * h])
        rs = np.array([0.0, 0.19 * h * g, 0.19 * h * g, 0.09 * h * g, 0.08 * h * g, 0.0])
        parts.append(lathe(rs, zs, 32, v=zs / zs.max()).uv_region(*QUADRANTS["a"]))
    else:
        for side in (-1, 1):
            leg = cylinder(0.045 * h * g, 0.45 * h, 16).transformed(
                translation(0, side * 0.05 * h * g, 0)
            )
            parts.append(leg.uv_region(*QUADRANTS["a"]))
            foot = box(
                (0.11 * h, 0.07 * h * g, 0.03 * h), (0.02 * h, side * 0.05 * h * g, 0.015 * h)
            )
            parts.append(foot.uv_region(*QUADRANTS["d"]))
    torso = ellipsoid((0.085 * h * g, 0.11 * h * g, 0.17 * h)).transformed(
        translation(0, 0, 0.6 * h)
    )
    parts.append(torso.uv_region(*QUADRANTS["b"]))
    head = ellipsoid((head_r, head_r, head_r * 1.05), 28).transformed(
        translation(0, 0, 0.8 * h + head_r * 0.9)
    )
    parts.append(head.uv_region(*QUADRANTS["c"]))
    for side in (-1, 1):
        arm = cylinder(0.03 * h * g, 0.3 * h, 12).transformed(
            translation(0, side * 0.13 * h * g, 0.75 * h) @ rot_x(-side * (np.pi - 0.25))
        )
        parts.append(arm.uv_region(*QUADRANTS["d"]))
    return merge(parts)


def _toy(p: Params) -> Mesh:
    s = p["s"]
    kind = p["kind"]
    parts: list[Mesh] = []
    if kind == "car":
        parts.append(
            box((0.16 * s, 0.075 * s, 0.045 * s), (0, 0, 0.04 * s)).uv_region(*QUADRANTS["a"])
        )
        parts.append(
            box((0.08 * s, 0.065 * s, 0.04 * s), (-0.01 * s, 0, 0.08 * s)).uv_region(
                *QUADRANTS["b"]
            )
        )
        for x in (-0.05, 0.05):
            for y in (-0.04, 0.04):
                w = cylinder(0.022 * s, 0.018 * s, 16).transformed(
                    translation(x * s, y * s + np.sign(y) * 0.009 * s, 0.022 * s) @ rot_x(np.pi / 2)
                )
                parts.append(w.uv_region(*QUADRANTS["c"]))
    elif kind == "duck":
        parts.append(
            ellipsoid((0.06 * s, 0.045 * s, 0.04 * s))
            .transformed(translation(0, 0, 0.04 * s))
            .uv_region(*QUADRANTS["a"])
        )
        parts.append(
            ellipsoid((0.03 * s, 0.03 * s, 0.03 * s))
            .transformed(translation(0.035 * s, 0, 0.095 * s))
            .uv_region(*QUADRANTS["b"])
        )
        parts.append(
            ellipsoid((0.02 * s, 0.012 * s, 0.006 * s))
            .transformed(translation(0.07 * s, 0, 0.09 * s))
            .uv_region(*QUADRANTS["c"])
        )
    elif kind == "blocks":
        z = 0.0
        for i in range(p["parts"]):
            e = (0.055 - 0.008 * i) * s
            parts.append(box((e, e, e), (0, 0, z + e / 2)).uv_region(*list(QUADRANTS.values())[i]))
            z += e
    else:  # robot
        parts.append(
            box((0.05 * s, 0.07 * s, 0.06 * s), (0, 0, 0.03 * s)).uv_region(*QUADRANTS["a"])
        )
        parts.append(
            box((0.05 * s, 0.08 * s, 0.07 * s), (0, 0, 0.095 * s)).uv_region(*QUADRANTS["b"])
        )
        parts.append(
            box((0.045 * s, 0.05 * s, 0.045 * s), (0, 0, 0.155 * s)).uv_region(*QUADRANTS["c"])
        )
        parts.append(
            cylinder(0.003 * s, 0.025 * s, 8)
            .transformed(translation(0, 0, 0.177 * s))
            .uv_region(*QUADRANTS["d"])
        )
    return merge(parts)
