"""Label fusion of per-frame segments into a voxel map whose instance ids hold across frames.

Each instance voxel keeps one label and a confidence (a streaming majority vote): a frame's vote
for the same label raises the confidence, any other vote (background included) lowers it and
replaces the label once it reaches zero. Only segment points create voxels; background points
only vote on voxels that exist, which keeps the layer to the objects. Each voxel also keeps the
mean of the segment points in it, so masks can be rendered tighter than whole voxels.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from tasks.mapping.association import best_partner, greedy_one_to_one, segment_overlaps
from tasks.mapping.config import MapConfig
from tasks.mapping.observation import FLUSH, STEPS, WHOLE, FrameObservation, observe_frame
from tasks.mapping.occupancy import (
    FREE,
    OCCUPIED,
    FloorGrid,
    OccupancyLayer,
    estimate_floor_z,
    floor_grid,
    free_voxels,
)
from tasks.mapping.touching import touching_groups
from tasks.mapping.voxel_keys import (
    connected_clusters,
    label_boxes,
    lookup,
    pack,
    unique_sorted,
    unpack,
    voxel_centres,
)

I32 = NDArray[np.int32]
I64 = NDArray[np.int64]
F32 = NDArray[np.float32]
F64 = NDArray[np.float64]
Intrinsics = tuple[float, float, float, float]

def _insert_zero_rows(rows: F64, at: I64) -> F64:
    """np.insert(rows, at, 0.0, axis=0) for an N x 3 array, done on a view holding one item per
    row: numpy's own axis-0 insert is about 6x slower at a map's sizes."""
    row = np.dtype((np.void, rows.dtype.itemsize * rows.shape[1]))
    items = np.ascontiguousarray(rows).view(row).ravel()
    grown = np.insert(items, at, np.zeros(1, dtype=row))
    return grown.view(rows.dtype).reshape(-1, rows.shape[1])


@dataclass(frozen=True)
class InstanceSummary:
    instance_id: int
    voxel_count: int
    centroid: tuple[float, float, float]
    bbox_min: tuple[float, float, float]
    bbox_max: tuple[float, float, float]
    n_observations: int
    class_name: str | None


class InstanceMap:
    def __init__(self, config: MapConfig) -> None:
        self.config = config
        self._keys: I64 = np.empty(0, dtype=np.int64)
        self._labels: I32 = np.empty(0, dtype=np.int32)
        self._conf: I32 = np.empty(0, dtype=np.int32)
        self._point_sums: F64 = np.empty((0, 3), dtype=np.float64)
        self._point_counts: I32 = np.empty(0, dtype=np.int32)
        self._observations: dict[int, int] = {}
        # instance -> [depth-step outline samples, flush ones, views seen whole, views sampled]
        self._outline: dict[int, I64] = {}
        self._class_names: dict[int, str | None] = {}
        self._co_occurrence: dict[tuple[int, int], int] = {}
        self._merged_into: dict[int, int] = {}
        self._next_id = 1
        self._occupancy = OccupancyLayer(config.occupancy_voxel)
        self.revision = 0

    # -- fusion ---------------------------------------------------------------------------------

    def integrate(
        self,
        labels: NDArray[np.integer],
        depth_m: NDArray[np.floating],
        intrinsics: Intrinsics,
        camera_to_world: NDArray[np.floating],
    ) -> dict[int, int]:
        """Fuse one frame (labels: 0 none, 1..N segments); returns segment -> instance id."""
        return self.fuse(observe_frame(self.config, labels, depth_m, intrinsics, camera_to_world))

    def fuse(self, frame: FrameObservation) -> dict[int, int]:
        """Fuse a frame observed with this map's config (see integrate)."""
        self.revision += 1
        if len(frame.points) == 0:
            return {}
        self._occupancy.add_keys(frame.occupancy_keys)
        assignment = self._associate(frame.keys, frame.segs)

        lut = np.full(int(frame.segs.max(initial=0)) + 1, -1, dtype=np.int32)
        lut[0] = 0
        for seg, inst in assignment.items():
            lut[seg] = inst
        self._vote(frame.keys, frame.points, lut[frame.segs])
        if frame.outline is not None:
            for seg_id, inst in assignment.items():
                row = frame.outline[seg_id]
                self._outline[inst] += (row[STEPS], row[FLUSH], row[WHOLE], 1)
        self._merge_co_occurring()
        return {seg: self._canonical(inst) for seg, inst in assignment.items()}

    def _associate(self, keys: I64, segs: I32) -> dict[int, int]:
        cfg = self.config
        on_segment = segs > 0
        if not on_segment.any():
            return {}
        pos = lookup(self._keys, keys[on_segment])
        labelled = np.zeros(len(pos), dtype=np.int32)
        known = pos[pos >= 0]
        labelled[pos >= 0] = np.where(self._conf[known] > 0, self._labels[known], 0)
        overlaps = segment_overlaps(segs[on_segment], labelled)

        assignment = greedy_one_to_one(
            overlaps.pair_segments,
            overlaps.pair_instances,
            overlaps.pair_fraction,
            cfg.association_min_overlap,
        )
        min_points = cfg.min_segment_px / cfg.pixel_stride**2
        for seg, n_points in zip(overlaps.segment_ids, overlaps.segment_points, strict=True):
            seg_id = int(seg)
            if seg_id in assignment:
                continue
            partner, fraction = best_partner(overlaps, seg_id)
            if fraction >= cfg.split_min_overlap:
                assignment[seg_id] = partner
            elif n_points >= min_points:
                assignment[seg_id] = self._new_instance()

        self._count_co_occurrence(
            assignment, overlaps.pair_segments, overlaps.pair_instances, overlaps.pair_fraction
        )
        for inst in set(assignment.values()):
            self._observations[inst] += 1
        return assignment

    def _new_instance(self) -> int:
        inst = self._next_id
        self._next_id += 1
        self._observations[inst] = 0
        self._outline[inst] = np.zeros(4, dtype=np.int64)
        self._class_names[inst] = None
        return inst

    def _count_co_occurrence(
        self, assignment: dict[int, int], pair_segs: I32, pair_insts: I32, fractions: F64
    ) -> None:
        pairs: set[tuple[int, int]] = set()
        for seg, other, fraction in zip(pair_segs, pair_insts, fractions, strict=True):
            inst = assignment.get(int(seg))
            if inst is None or inst == other or fraction < self.config.merge_overlap:
                continue
            pairs.add((min(inst, int(other)), max(inst, int(other))))
        for pair in pairs:
            self._co_occurrence[pair] = self._co_occurrence.get(pair, 0) + 1

    def _vote(self, keys: I64, points: F64, point_instances: I32) -> None:
        """One vote per voxel per frame: the label most of the frame's points in it carry.
        ``keys`` are ascending (see FrameObservation), and so is every selection of them."""
        voting = point_instances >= 0
        keys, points, votes = keys[voting], points[voting], point_instances[voting]
        creating = unique_sorted(keys[votes > 0])[0]
        new = creating[lookup(self._keys, creating, ascending=True) < 0]
        if len(new):
            at = np.searchsorted(self._keys, new)
            self._keys = np.insert(self._keys, at, new)
            self._labels = np.insert(self._labels, at, 0)
            self._conf = np.insert(self._conf, at, 0)
            self._point_sums = _insert_zero_rows(self._point_sums, at)
            self._point_counts = np.insert(self._point_counts, at, 0)
        pos = lookup(self._keys, keys, ascending=True)
        known = pos >= 0
        pos, points, votes = pos[known], points[known], votes[known]
        if len(pos) == 0:
            return
        self._add_points(pos[votes > 0], points[votes > 0])

        width = np.int64(int(votes.max()) + 1)
        codes, counts = unique_sorted(pos * width + votes)
        code_voxel, code_vote = codes // width, (codes % width).astype(np.int32)
        best = np.lexsort((code_vote, -counts, code_voxel))
        voxels, first = np.unique(code_voxel[best], return_index=True)
        label = code_vote[best][first]

        same = self._labels[voxels] == label
        conf = self._conf[voxels] + np.where(same, 1, -1)
        replace = conf <= 0
        self._labels[voxels] = np.where(replace, label, self._labels[voxels])
        self._conf[voxels] = np.where(replace, 1, conf)

    def _add_points(self, pos: I64, points: F64) -> None:
        """Add points to the sums of the voxels at ``pos`` (ascending)."""
        if len(pos) == 0:
            return
        starts = np.flatnonzero(np.concatenate([[True], pos[1:] != pos[:-1]]))
        self._point_sums[pos[starts]] += np.add.reduceat(points, starts, axis=0)
        self._point_counts[pos[starts]] += np.diff(starts, append=len(pos)).astype(np.int32)

    # -- merging and pruning --------------------------------------------------------------------

    def _merge_co_occurring(self) -> None:
        due = sorted(p for p, n in self._co_occurrence.items() if n >= self.config.merge_min_frames)
        for a, b in due:
            keep, drop = self._canonical(a), self._canonical(b)
            if keep != drop:
                self._merge(min(keep, drop), max(keep, drop))

    def _canonical(self, inst: int) -> int:
        return inst if inst in self._observations else self._merged_into.get(inst, inst)

    def _merge(self, keep: int, drop: int) -> None:
        self._labels[self._labels == drop] = keep
        self._observations[keep] += self._observations.pop(drop)
        self._outline[keep] += self._outline.pop(drop)
        self._class_names.pop(drop)
        for old, target in list(self._merged_into.items()):
            if target == drop:
                self._merged_into[old] = keep
        self._merged_into[drop] = keep
        merged: dict[tuple[int, int], int] = {}
        for (a, b), n in self._co_occurrence.items():
            a, b = (keep if a == drop else a), (keep if b == drop else b)
            if a != b:
                pair = (min(a, b), max(a, b))
                merged[pair] = merged.get(pair, 0) + n
        self._co_occurrence = merged

    def finalize(self) -> None:
        """Merge co-occurring instances, drop rare, small or flush ones, join touching ones,
        renumber densely 1..K."""
        self._merge_co_occurring()
        labelled = (self._labels > 0) & (self._conf > 0)
        if self.config.cluster_gap_voxels > 0:
            labelled &= self._in_largest_cluster(labelled)
        counts = np.bincount(self._labels[labelled], minlength=self._next_id)
        too_long = self._too_long(labelled)
        survivors = [
            inst
            for inst in sorted(self._observations)
            if self._observations[inst] >= self.config.min_observations
            and counts[inst] >= self.config.min_voxels
            and not too_long[inst]
        ]
        # Flush pieces go before the join: a piece of wall touching an object would otherwise
        # join it, and the object's outline would carry the piece past the rule.
        if self.config.min_outline_steps is not None:
            survivors = [i for i in survivors if self._stands_out(i, self.config.min_outline_steps)]
        if self.config.min_whole_views is not None:
            survivors = [i for i in survivors if self._seen_whole(i, self.config.min_whole_views)]
        if self.config.merge_touching_contact is not None:
            survivors = self._join_touching(
                labelled, survivors, self.config.merge_touching_contact
            )
        renumber = np.zeros(self._next_id, dtype=np.int32)
        renumber[survivors] = np.arange(1, len(survivors) + 1, dtype=np.int32)
        new_labels = np.where(labelled, renumber[self._labels], 0)
        keep = new_labels > 0
        self._keys, self._labels, self._conf = self._keys[keep], new_labels[keep], self._conf[keep]
        self._point_sums, self._point_counts = self._point_sums[keep], self._point_counts[keep]
        self._observations = {int(renumber[i]): self._observations[i] for i in survivors}
        self._outline = {int(renumber[i]): self._outline[i] for i in survivors}
        self._class_names = {int(renumber[i]): self._class_names[i] for i in survivors}
        self._co_occurrence = {}
        self._merged_into.clear()
        self._next_id = len(survivors) + 1
        self.revision += 1

    def _join_touching(
        self, labelled: NDArray[np.bool_], survivors: list[int], min_contact: float
    ) -> list[int]:
        """Join surviving instances whose voxels touch (see tasks/mapping/touching.py); returns
        the instances left."""
        alive = labelled & np.isin(self._labels, survivors)
        max_side = self.config.max_instance_side_voxels
        joins = touching_groups(self._keys[alive], self._labels[alive], min_contact, max_side)
        target = np.arange(self._next_id, dtype=np.int32)
        for inst, into in joins.items():
            if inst != into:
                target[inst] = into
                self._observations[into] += self._observations[inst]
                self._outline[into] += self._outline[inst]
        self._labels = np.where(alive, target[self._labels], self._labels).astype(np.int32)
        return [inst for inst in survivors if joins.get(inst, inst) == inst]

    def _stands_out(self, inst: int, min_share: float) -> bool:
        """Whether at least ``min_share`` of the instance's outline samples are depth steps
        (an instance with no outline sample with valid depth on both sides is kept)."""
        steps, flush = (int(x) for x in self._outline[inst][:2])
        return steps + flush == 0 or steps >= min_share * (steps + flush)

    def _seen_whole(self, inst: int, min_views: int) -> bool:
        """Whether at least ``min_views`` of the instance's segments were seen whole (an
        instance with no sampled view, as in a map loaded from its arrays, is kept)."""
        whole, views = (int(x) for x in self._outline[inst][2:])
        return views == 0 or whole >= min_views

    def outline_step_share(self) -> dict[int, float | None]:
        """Per instance, the share of its outline samples that were depth steps."""
        return {
            i: (float(o[0]) / float(o[:2].sum()) if o[:2].sum() else None)
            for i, o in sorted(self._outline.items())
        }

    def _in_largest_cluster(self, labelled: NDArray[np.bool_]) -> NDArray[np.bool_]:
        """Mask of the labelled voxels lying in their instance's largest spatial cluster: stray
        voxels (flying pixels, a wall patch voted in once) do not stretch an instance."""
        idx = np.flatnonzero(labelled)
        out = np.zeros(len(self._labels), dtype=bool)
        if len(idx) == 0:
            return out
        labels = self._labels[idx]
        cluster = connected_clusters(self._keys[idx], labels, self.config.cluster_gap_voxels)
        roots, sizes = np.unique(cluster, return_counts=True)
        root_label = labels[roots]
        order = np.lexsort((roots, -sizes, root_label))  # per label: largest cluster first
        _, first = np.unique(root_label[order], return_index=True)
        best = roots[order][first]
        out[idx[np.isin(cluster, best)]] = True
        return out

    def _too_long(self, labelled: NDArray[np.bool_]) -> NDArray[np.bool_]:
        """Per instance id: whether its labelled voxels span more than max_instance_extent_m."""
        too_long = np.zeros(self._next_id, dtype=bool)
        ids, _, lo, hi = label_boxes(self._keys[labelled], self._labels[labelled])
        side = (hi - lo).max(axis=1, initial=0) + 1
        too_long[ids] = side > self.config.max_instance_side_voxels
        return too_long

    # -- read-out -------------------------------------------------------------------------------

    def instance_voxels(self) -> tuple[I32, I32]:
        """Voxels currently carrying an instance label, and those labels."""
        live = (self._labels > 0) & (self._conf > 0)
        return unpack(self._keys[live]), self._labels[live].copy()

    def instance_points(self) -> F64:
        """Mean segment point of each voxel instance_voxels() returns, in the same order."""
        live = (self._labels > 0) & (self._conf > 0)
        counts = self._point_counts[live]
        centres = voxel_centres(unpack(self._keys[live]), self.config.voxel_size)
        means = self._point_sums[live] / np.maximum(counts, 1)[:, None]
        return np.where(counts[:, None] > 0, means, centres)

    def instances(self) -> list[InstanceSummary]:
        ijk, ids = self.instance_voxels()
        if len(ids) == 0:
            return []
        order = np.argsort(ids, kind="stable")
        ids, centres = ids[order], voxel_centres(ijk[order], self.config.voxel_size)
        uniq, start, count = np.unique(ids, return_index=True, return_counts=True)
        sums = np.add.reduceat(centres, start, axis=0)
        lo = np.minimum.reduceat(centres, start, axis=0) - self.config.voxel_size / 2
        hi = np.maximum.reduceat(centres, start, axis=0) + self.config.voxel_size / 2
        out = []
        for k, inst in enumerate(uniq):
            i = int(inst)
            c = sums[k] / count[k]
            out.append(
                InstanceSummary(
                    i,
                    int(count[k]),
                    (float(c[0]), float(c[1]), float(c[2])),
                    (float(lo[k, 0]), float(lo[k, 1]), float(lo[k, 2])),
                    (float(hi[k, 0]), float(hi[k, 1]), float(hi[k, 2])),
                    self._observations.get(i, 0),
                    self._class_names.get(i),
                )
            )
        return out

    def floor_z(self) -> float:
        if self.config.floor_z is not None:
            return self.config.floor_z
        return estimate_floor_z(self._occupancy.occupied(), self.config.occupancy_voxel)

    def floor_grid(self) -> FloorGrid:
        cfg = self.config
        return floor_grid(
            self._occupancy.occupied(),
            cfg.occupancy_voxel,
            self.floor_z(),
            cfg.step_height,
            cfg.robot_height,
        )

    def occupancy_voxels(self) -> tuple[I32, NDArray[np.uint8]]:
        """Occupied voxels (state 1) and the free floor-band voxels (state 2)."""
        occupied = self._occupancy.occupied()
        free = free_voxels(self.floor_grid(), self.config.step_height)
        states = np.concatenate(
            [
                np.full(len(occupied), OCCUPIED, dtype=np.uint8),
                np.full(len(free), FREE, dtype=np.uint8),
            ]
        )
        return np.concatenate([occupied, free]).astype(np.int32), states

    # -- persistence ----------------------------------------------------------------------------

    def to_arrays(self) -> dict[str, NDArray[np.generic]]:
        ijk, ids = self.instance_voxels()
        summary_ids = np.array(sorted(self._observations), dtype=np.int32)
        return {
            "voxel_size": np.array([self.config.voxel_size], dtype=np.float64),
            "occupancy_voxel": np.array([self.config.occupancy_voxel], dtype=np.float64),
            "instance_ijk": ijk,
            "instance_ids": ids,
            "instance_points": self.instance_points().astype(np.float32),
            "occupied_ijk": self._occupancy.occupied(),
            "occupied_hits": self._occupancy.hits(),
            "summary_ids": summary_ids,
            "summary_observations": np.array(
                [self._observations[i] for i in summary_ids.tolist()], dtype=np.int32
            ),
        }

    @classmethod
    def from_arrays(cls, arrays: dict[str, NDArray[np.generic]], config: MapConfig) -> InstanceMap:
        """Inverse of to_arrays; the voxel sizes stored with the arrays must match config."""
        for name in ("voxel_size", "occupancy_voxel"):
            if not np.isclose(float(arrays[name][0]), float(getattr(config, name))):
                raise ValueError(f"{name} {arrays[name][0]} does not match config")
        m = cls(config)
        keys = pack(np.asarray(arrays["instance_ijk"], dtype=np.int32))
        order = np.argsort(keys, kind="stable")
        m._keys = keys[order]
        m._labels = np.asarray(arrays["instance_ids"], dtype=np.int32)[order]
        m._conf = np.ones(len(keys), dtype=np.int32)
        m._point_sums = np.asarray(arrays["instance_points"], dtype=np.float64)[order]
        m._point_counts = np.ones(len(keys), dtype=np.int32)
        m._occupancy = OccupancyLayer.from_voxels(
            config.occupancy_voxel,
            np.asarray(arrays["occupied_ijk"], dtype=np.int32),
            np.asarray(arrays["occupied_hits"], dtype=np.int32),
        )
        ids = np.asarray(arrays["summary_ids"]).tolist()
        obs = np.asarray(arrays["summary_observations"]).tolist()
        m._observations = dict(zip(ids, obs, strict=True))
        m._outline = {i: np.zeros(4, dtype=np.int64) for i in ids}
        m._class_names = dict.fromkeys(ids)
        m._next_id = max(ids, default=0) + 1
        return m
