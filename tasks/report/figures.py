"""Matplotlib figures of the report, each returned as PNG bytes (Agg canvas, no pyplot state)."""

from __future__ import annotations

import io
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from matplotlib import patheffects
from matplotlib.axes import Axes
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure
from matplotlib.ticker import NullFormatter

from tasks.report.data import F64, Curve, MapLayers, Quality, TruthObject, method_label

LOSS_KEYS = ("total", "sim", "ce", "domain")
CROP_GREY = "#b8bec6"
TARGET_BLUE = "#1f77b4"
PHOTO_ORANGE = "#ff7f0e"
TARGET_RED = "#d62728"
DPI = 110


def _png(fig: Figure) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI)
    return buf.getvalue()


def _grid(n: int, cols: int, cell: tuple[float, float]) -> tuple[Figure, list[Axes]]:
    cols = max(1, min(cols, n))
    rows = math.ceil(n / cols)
    fig = Figure(figsize=(cell[0] * cols, cell[1] * rows), layout="constrained")
    axes = [fig.add_subplot(rows, cols, i + 1) for i in range(n)]
    return fig, axes


def _no_data(ax: Axes, what: str) -> None:
    ax.text(0.5, 0.5, f"no {what} yet", ha="center", va="center", color="grey",
            transform=ax.transAxes)
    ax.set_xticks([])
    ax.set_yticks([])


def curves_png(curves: Sequence[Curve]) -> bytes:
    """One panel per model: each loss term per epoch."""
    fig, axes = _grid(len(curves), 4, (3.4, 2.6))
    for ax, c in zip(axes, curves, strict=True):
        epochs = [int(e["epoch"] or 0) for e in c.epochs]
        for key in LOSS_KEYS:
            values = [e.get(key) for e in c.epochs]
            if any(v is not None for v in values):
                ax.plot(epochs, [np.nan if v is None else v for v in values], marker=".",
                        label=key, lw=1.4 if key == "total" else 1.0)
        shots = f", {c.shots} shots" if c.shots is not None else ""
        ax.set_title(f"{method_label(c.method)}{shots}\n{c.model_version}", fontsize=8)
        ax.set_xlabel("epoch", fontsize=8)
        ax.set_ylabel("loss", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    return _png(fig)


@dataclass(frozen=True)
class LatentPanel:
    title: str
    crops: F64  # n x 2
    crop_is_target: np.ndarray  # bool per crop
    photos: F64  # n x 2


def latent_png(panels: Sequence[LatentPanel]) -> bytes:
    """Small multiples of the 2-D projection: robot crops vs photos, target crops marked."""
    fig, axes = _grid(len(panels), 4, (3.6, 3.3))
    for ax, p in zip(axes, panels, strict=True):
        other = p.crops[~p.crop_is_target]
        target = p.crops[p.crop_is_target]
        ax.scatter(other[:, 0], other[:, 1], s=5, c=CROP_GREY, lw=0, label="robot crop")
        ax.scatter(target[:, 0], target[:, 1], s=7, c=TARGET_BLUE, lw=0,
                   label="robot crop of a target")
        ax.scatter(p.photos[:, 0], p.photos[:, 1], s=9, c=PHOTO_ORANGE, marker="^", lw=0,
                   label="photo")
        ax.set_title(p.title, fontsize=9)
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_xlabel("PC 1", fontsize=8)
        ax.set_ylabel("PC 2", fontsize=8)
    fig.legend(*axes[0].get_legend_handles_labels(), loc="outside lower center", ncols=3,
               fontsize=8, markerscale=2.5, frameon=False)
    return _png(fig)


def _cells(ijk: np.ndarray) -> np.ndarray:
    return np.unique(ijk[:, :2], axis=0) if len(ijk) else np.zeros((0, 2), np.int32)


def _obstacles(occupied: np.ndarray, free: np.ndarray, voxel: float) -> np.ndarray:
    """Occupied columns with a voxel in the robot's height band: from the free layer's level
    (the band's floor; without one, 10 cm over the most common level) up 1.2 m."""
    if not len(occupied):
        return occupied[:, :2]
    if len(free):
        low = int(free[:, 2].min())
    else:
        levels, counts = np.unique(occupied[:, 2], return_counts=True)
        low = int(levels[np.argmax(counts)]) + max(1, round(0.1 / voxel))
    band = occupied[(occupied[:, 2] >= low) & (occupied[:, 2] <= low + round(1.2 / voxel))]
    return _cells(band)


def _map_figure(layers: MapLayers, points: np.ndarray) -> Figure:
    """A figure whose axes follow the map's aspect ratio."""
    v = layers.voxel_size
    corners = [points] + [c * v for c in (layers.occupied[:, :2], layers.free[:, :2]) if len(c)]
    xy = np.concatenate([c for c in corners if len(c)])
    w, h = np.ptp(xy, axis=0) + 0.5
    width = 11.0
    height = float(np.clip((width - 2.8) * h / w + 0.8, 3.5, 12.0))
    return Figure(figsize=(width, height), layout="constrained")


def map_png(layers: MapLayers, targets: dict[str, tuple[float, float]],
            truth: Sequence[TruthObject]) -> bytes:
    """Top-down map: occupancy underneath, instance centroids, targets named."""
    points = np.concatenate([layers.centroids, np.array(list(targets.values())).reshape(-1, 2),
                             np.array([(t.x, t.y) for t in truth]).reshape(-1, 2)])
    fig = _map_figure(layers, points)
    ax = fig.add_subplot(1, 1, 1)
    v = layers.voxel_size
    seen, free = _cells(layers.occupied), _cells(layers.free)
    blocked = _obstacles(layers.occupied, layers.free, v)
    if len(seen) or len(free):
        both = np.concatenate([c for c in (seen, free) if len(c)])
        lo, hi = both.min(axis=0), both.max(axis=0)
        grid = np.zeros((int(hi[1] - lo[1] + 1), int(hi[0] - lo[0] + 1)), np.uint8)
        for value, cells in ((1, seen), (2, free), (3, blocked)):
            if len(cells):
                grid[cells[:, 1] - lo[1], cells[:, 0] - lo[0]] = value
        cmap = ListedColormap(["#ffffff", "#e4e4e4", "#d5ecd4", "#5b5b5b"])
        extent = (lo[0] * v, (hi[0] + 1) * v, lo[1] * v, (hi[1] + 1) * v)
        ax.imshow(grid, origin="lower", extent=extent, cmap=cmap, vmin=0, vmax=3,
                  interpolation="nearest")
        for colour, label in (("#d5ecd4", "free floor"), ("#5b5b5b", "occupied at robot height"),
                              ("#e4e4e4", "occupied below or above")):
            ax.scatter([], [], marker="s", s=40, c=colour, label=label)
    xy = layers.centroids
    if len(xy):
        ax.scatter(xy[:, 0], xy[:, 1], s=12, c=TARGET_BLUE, alpha=0.6, lw=0,
                   label=f"instance centroid ({len(xy)})")
    if targets:
        txy = np.array(list(targets.values()))
        ax.scatter(txy[:, 0], txy[:, 1], s=70, marker="*", c=TARGET_RED, edgecolors="black",
                   lw=0.5, zorder=3, label=f"target instance ({len(targets)})")
        for name, (x, y) in targets.items():
            ax.annotate(name, (x, y), xytext=(5, 5), textcoords="offset points", fontsize=8,
                        color="#7a1010", zorder=5, path_effects=[
                            patheffects.withStroke(linewidth=2.5, foreground="white")])
    if truth:
        ax.scatter([t.x for t in truth], [t.y for t in truth], s=40, marker="x", c="black",
                   lw=1.0, zorder=6, label="ground-truth target centre")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.grid(alpha=0.25)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return _png(fig)


def _hist(ax: Axes, values: np.ndarray, title: str, xlabel: str, log: bool = False) -> None:
    ax.set_title(title, fontsize=9)
    ax.set_xlabel(xlabel, fontsize=8)
    ax.tick_params(labelsize=7)
    if not len(values):
        _no_data(ax, "data")
        return
    positive = values[values > 0]
    if log and len(positive) == len(values) and positive.max() > 10 * positive.min():
        bins: int | list[float] = np.geomspace(positive.min(), positive.max(), 40).tolist()
        ax.set_xscale("log")
        ax.xaxis.set_minor_formatter(NullFormatter())
    elif values.dtype.kind in "iu":
        lo, hi = int(values.min()), int(values.max())
        step = max(1, math.ceil((hi - lo + 1) / 40))
        bins = np.arange(lo - 0.5, hi + step + 0.5, step).tolist()
    else:
        bins = 40
    ax.hist(values, bins=bins, color=TARGET_BLUE, alpha=0.85)
    median = float(np.median(values))
    ax.axvline(median, color=TARGET_RED, lw=1, label=f"median {median:.4g}")
    ax.legend(fontsize=7)
    ax.set_ylabel("count", fontsize=8)


def quality_png(q: Quality) -> bytes:
    fig, axes = _grid(4, 4, (3.4, 2.8))
    _hist(axes[0], q.frame_blur, f"frame blur score ({len(q.frame_blur)} frames)",
          "variance of the Laplacian", log=True)
    _hist(axes[1], q.crop_blur, f"crop blur score ({len(q.crop_blur)} crops)",
          "variance of the Laplacian", log=True)
    _hist(axes[2], q.crops_per_instance,
          f"crops per instance ({len(q.crops_per_instance)} instances)", "crops")
    _hist(axes[3], q.crop_sides.max(axis=1) if len(q.crop_sides) else q.crop_sides[:, 0],
          "crop size", "longer side (px)")
    return _png(fig)
