"""The frames table's depth encoding: exact round trip, clear errors for payloads that misfit."""

from __future__ import annotations

import cv2
import numpy as np
import pyarrow as pa
import pytest

from tasks.frame_codec import (
    decode_depth_m,
    decode_depth_mm,
    decode_rgb,
    encode_depth_mm,
    in_frame_order,
    iter_frames,
)


def test_depth_round_trips_every_value() -> None:
    rng = np.random.default_rng(0)
    mm = rng.integers(0, 65536, (48, 64), dtype=np.uint16)
    mm[0, 0], mm[0, 1] = 0, 65535
    back = decode_depth_mm(encode_depth_mm(mm), (48, 64))
    assert back.dtype == np.uint16 and np.array_equal(back, mm)
    metres = decode_depth_m(encode_depth_mm(mm), (48, 64))
    assert metres.dtype == np.float32
    np.testing.assert_allclose(metres, mm.astype(np.float32) * 1e-3, rtol=1e-7)


def test_smooth_depth_compresses() -> None:
    rows = np.linspace(500, 4000, 480, dtype=np.float64)[:, None] * np.ones((1, 640))
    assert len(encode_depth_mm(rows.astype(np.uint16))) < 480 * 640 * 2 / 4


def test_missing_depth_reads_as_no_reading() -> None:
    assert not decode_depth_m(None, (4, 5)).any()


def test_payload_of_another_size_is_refused() -> None:
    data = encode_depth_mm(np.ones((10, 10), np.uint16))
    with pytest.raises(ValueError, match="depth payload is 10x10, the frame 20x20"):
        decode_depth_mm(data, (20, 20))
    with pytest.raises(ValueError, match="undecodable depth payload"):
        decode_depth_mm(data[:8] + b"not zstd", (10, 10))
    with pytest.raises(ValueError, match="undecodable depth payload"):
        decode_depth_mm(data[:-3], (10, 10))


def test_only_uint16_images_are_encoded() -> None:
    with pytest.raises(ValueError, match="uint16"):
        encode_depth_mm(np.ones((4, 4), np.float32))  # type: ignore[arg-type]


def test_reduced_colour_decode_is_a_smaller_image_of_the_same_scene() -> None:
    rng = np.random.default_rng(1)
    small = rng.integers(0, 256, (31, 41, 3), dtype=np.uint8)
    rgb = cv2.resize(small, (321, 241), interpolation=cv2.INTER_CUBIC)  # smooth, odd-sized
    jpeg = cv2.imencode(".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))[1].tobytes()
    full = decode_rgb(jpeg)
    half = decode_rgb(jpeg, reduce=2)
    assert full.shape == (241, 321, 3) and half.shape == (121, 161, 3)
    area = cv2.resize(full[:240, :320], (160, 120), interpolation=cv2.INTER_AREA)
    assert np.abs(half[:120, :160].astype(int) - area.astype(int)).mean() < 3
    with pytest.raises(ValueError, match="reduce"):
        decode_rgb(jpeg, reduce=3)


def test_frame_order_sorts_only_tables_out_of_order() -> None:
    ordered = pa.table({"frame_idx": [0, 1, 1, 5], "tag": ["a", "b", "c", "d"]})
    assert in_frame_order(ordered) is ordered  # no copy of a table read back in order
    shuffled = pa.table({"frame_idx": [5, 1, 0, 1], "tag": ["d", "b", "a", "c"]})
    back = in_frame_order(shuffled)
    assert back.column("frame_idx").to_pylist() == [0, 1, 1, 5]
    assert back.column("tag").to_pylist() == ["a", "b", "c", "d"]  # stable among equal indices


def test_frames_come_in_frame_order_with_their_own_images() -> None:
    n, h, w = 40, 8, 12  # more rows than one conversion batch
    order = np.random.default_rng(0).permutation(n)
    rgb, depth = [], []
    for i in order:
        ok, png = cv2.imencode(".png", np.full((h, w, 3), int(i), np.uint8))
        assert ok
        rgb.append(png.tobytes())
        depth.append(encode_depth_mm(np.full((h, w), 1000 + int(i), np.uint16)))
    table = pa.table({
        "frame_idx": pa.array(order, pa.int32()), "stamp_ns": pa.array(order * 10, pa.int64()),
        "width": [w] * n, "height": [h] * n, "fx": [10.0] * n, "fy": [10.0] * n,
        "cx": [6.0] * n, "cy": [4.0] * n, "rgb": rgb, "depth_mm": depth,
    })
    frames = list(iter_frames(table))
    assert [f.frame_idx for f in frames] == list(range(n))
    for f in frames:
        assert f.stamp_ns == 10 * f.frame_idx and int(f.rgb[0, 0, 0]) == f.frame_idx
        assert np.allclose(f.depth_m, (1000 + f.frame_idx) * 1e-3)
