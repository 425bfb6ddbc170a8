"""Which segments a frame shows whole: clear of the image's bottom and side edges, and with their
outline not mostly hidden by nearer surfaces (the map drops instances never seen so; see
tests/test_mapping.py for the rule on a scene)."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.typing import NDArray

from tasks.mapping import MapConfig
from tasks.mapping.observation import OUTLINE_GAP_PX, WHOLE, observe_frame

H, W = 120, 160
SMALL = (100.0, 100.0, W / 2, H / 2)


def square_frame(top: int, left: int) -> NDArray[np.int32]:
    """Labels of a 30 px square segment with its top left corner at (top, left)."""
    labels = np.zeros((H, W), dtype=np.int32)
    labels[top : top + 30, left : left + 30] = 1
    return labels


def whole(
    labels: NDArray[np.int32], depth: NDArray[np.float32], config: MapConfig | None = None
) -> bool:
    every_pixel = (config or MapConfig()).model_copy(update={"pixel_stride": 1})
    obs = observe_frame(every_pixel, labels, depth, SMALL, np.eye(4))
    assert obs.outline is not None
    return bool(obs.outline[1, WHOLE])


@pytest.mark.parametrize(
    ("top", "left", "by_default", "with_bottom"),
    [
        (45, 65, True, True),
        (H - 30, 65, True, False),
        (0, 65, True, True),
        (45, 0, False, False),
        (45, W - 30, False, False),
    ],
    ids=["middle", "bottom edge", "top edge", "left edge", "right edge"],
)
def test_a_segment_running_out_of_a_side_is_not_seen_whole(
    top: int, left: int, by_default: bool, with_bottom: bool
) -> None:
    labels = square_frame(top, left)
    depth = np.full((H, W), 2.0, dtype=np.float32)
    depth[labels == 1] = 1.5
    assert whole(labels, depth) is by_default
    edges = MapConfig(whole_view_edges=("left", "right", "bottom"))
    assert whole(labels, depth, edges) is with_bottom


def test_a_segment_framed_by_nearer_surfaces_is_not_seen_whole() -> None:
    # A wall seen through a gap: the segment is the wall, what surrounds it is in front.
    labels = square_frame(45, 65)
    depth = np.full((H, W), 2.0, dtype=np.float32)
    assert whole(labels, depth)
    gap = OUTLINE_GAP_PX + 4
    depth[45 - gap : 75 + gap, 65 - gap : 95 + gap] = 1.0
    depth[labels == 1] = 2.0
    assert not whole(labels, depth)
    # Hidden along one side only (an object behind a smaller one) it is still seen whole.
    depth[:] = 2.0
    depth[labels == 1] = 1.5
    depth[60 : 75 + gap, 65 - gap : 70] = 1.0
    labels[60:75, 65:70] = 0
    assert whole(labels, depth)
