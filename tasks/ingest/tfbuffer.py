"""A small TF tree: static edges, and dynamic edges (from /tf or odometry) interpolated in time."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from tasks.transforms import F64, pose7_to_matrix, slerp


@dataclass
class Edge:
    parent: str
    source: str  # 'tf' | 'odometry' | 'static'
    stamps: list[int] = field(default_factory=list)
    poses: list[tuple[float, ...]] = field(default_factory=list)  # parent_T_child as pose7
    _t: NDArray[np.int64] | None = None
    _p: F64 | None = None

    def add(self, stamp_ns: int, pose7: tuple[float, ...]) -> None:
        self.stamps.append(stamp_ns)
        self.poses.append(pose7)
        self._t = None

    def _arrays(self) -> tuple[NDArray[np.int64], F64]:
        if self._t is None or self._p is None:
            order = np.argsort(np.asarray(self.stamps, dtype=np.int64), kind="stable")
            self._t = np.asarray(self.stamps, dtype=np.int64)[order]
            self._p = np.asarray(self.poses, dtype=np.float64)[order]
        return self._t, self._p

    def at(self, stamp_ns: int, tolerance_ns: int) -> F64 | None:
        """parent_T_child at a stamp: interpolated between neighbours no more than two
        tolerances apart, else the nearest sample within tolerance, else None."""
        if self.source == "static":
            return pose7_to_matrix(self.poses[-1])
        t, p = self._arrays()
        i = int(np.searchsorted(t, stamp_ns))
        if i < len(t) and t[i] == stamp_ns:
            return pose7_to_matrix(p[i])
        if 0 < i < len(t) and t[i] - t[i - 1] <= 2 * tolerance_ns:
            u = float(stamp_ns - t[i - 1]) / float(t[i] - t[i - 1])
            q = slerp(p[i - 1, 3:], p[i, 3:], u)
            xyz = (1 - u) * p[i - 1, :3] + u * p[i, :3]
            return pose7_to_matrix(np.concatenate([xyz, q]))
        gaps = {j: abs(int(t[j]) - stamp_ns) for j in (i - 1, i) if 0 <= j < len(t)}
        near = [j for j, gap in gaps.items() if gap <= tolerance_ns]
        return pose7_to_matrix(p[min(near, key=gaps.__getitem__)]) if near else None


class TfBuffer:
    """Each frame has one parent; the first source to publish an edge owns it."""

    def __init__(self) -> None:
        self.edges: dict[str, Edge] = {}

    def add(self, parent: str, child: str, stamp_ns: int, pose7: tuple[float, ...],
            source: str) -> None:
        parent, child = parent.strip("/"), child.strip("/")
        if not parent or not child or parent == child:
            return
        edge = self.edges.get(child)
        if edge is None:
            edge = self.edges[child] = Edge(parent, source)
        if edge.parent == parent and edge.source == source:
            edge.add(stamp_ns, pose7)

    @property
    def frames(self) -> set[str]:
        return set(self.edges) | {e.parent for e in self.edges.values()}

    def chain(self, frame: str) -> list[str]:
        """The frame and its ancestors up to the root."""
        out = [frame.strip("/")]
        while out[-1] in self.edges and len(out) <= len(self.edges):
            out.append(self.edges[out[-1]].parent)
        return out

    def root(self, frame: str) -> str:
        return self.chain(frame)[-1]

    def _to_ancestor(
        self, frame: str, ancestor: str, stamp_ns: int, tolerance_ns: int, static_only: bool
    ) -> tuple[F64, set[str]] | None:
        """ancestor_T_frame, and the sources of the edges used."""
        out, sources = np.eye(4), set[str]()
        for child in self.chain(frame):
            if child == ancestor:
                return out, sources
            edge = self.edges[child]
            if static_only and edge.source != "static":
                return None
            step = edge.at(stamp_ns, tolerance_ns)
            if step is None:
                return None
            out = step @ out
            sources.add(edge.source)
        return None

    def lookup(
        self, target: str, source: str, stamp_ns: int, tolerance_ns: int,
        static_only: bool = False,
    ) -> tuple[F64, set[str]] | None:
        """target_T_source at a stamp through the common ancestor, with the edge sources used;
        None when the frames are not connected or a dynamic edge has no sample near the stamp."""
        target, source = target.strip("/"), source.strip("/")
        up = self.chain(target)
        common = next((f for f in self.chain(source) if f in up), None)
        if common is None:
            return None
        a = self._to_ancestor(source, common, stamp_ns, tolerance_ns, static_only)
        b = self._to_ancestor(target, common, stamp_ns, tolerance_ns, static_only)
        if a is None or b is None:
            return None
        return np.linalg.inv(b[0]) @ a[0], a[1] | b[1]
