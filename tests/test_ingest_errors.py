"""Logs that cannot be ingested fail with a message naming the problem; a few bad messages don't."""

from __future__ import annotations

from pathlib import Path

import cv2
import pytest
from ingest_fixtures import BAGS, SEVENSCENES, copy_ros1, require, sevenscenes_frame

from tasks.ingest import IngestError, IngestOptions, LogMeta, ingest_log
from tasks.logs.fixtures import DEPTH_TOPIC, RGB_TOPIC, sevenscenes_to_log
from tasks.logs.writer import LogWriter

META = LogMeta("robot1", "kitchen", "log1")
N = 12


def _ingest(path: Path, **options: object) -> None:
    ingest_log(path, META, IngestOptions(**options), fingerprint="fp")  # type: ignore[arg-type]


@pytest.fixture(scope="module")
def raw_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return sevenscenes_to_log(require(SEVENSCENES), tmp_path_factory.mktemp("raw") / "raw.bag",
                              "ros1", with_tf=True, n_frames=N)


@pytest.fixture(scope="module")
def compressed_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return sevenscenes_to_log(require(SEVENSCENES), tmp_path_factory.mktemp("c") / "c.bag",
                              "ros1", with_tf=False, n_frames=N, compressed=True)


def _write_rgbd(path: Path, fmt: str, rgb_stamps: list[int], depth_stamps: list[int]) -> Path:
    _, bgr, depth, _ = sevenscenes_frame(0)
    rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
    with LogWriter(path, fmt) as log:  # type: ignore[arg-type]
        for t in rgb_stamps:
            log.camera_info("/camera/rgb/camera_info", t, "cam", 640, 480, 585, 585, 320, 240)
            log.image(RGB_TOPIC, t, "cam", rgb)
        for t in depth_stamps:
            log.depth(DEPTH_TOPIC, t, "cam", depth)
    return path


def test_missing_depth_topic_names_the_image_topics(tmp_path: Path) -> None:
    require(SEVENSCENES)
    bag = _write_rgbd(tmp_path / "nodepth.bag", "ros1", [10**18 + i * 10**8 for i in range(3)], [])
    with pytest.raises(IngestError, match=r"no depth topic in .*nodepth\.bag.*"
                                          r"image topics found: /camera/rgb/image_raw"):
        _ingest(bag)


@pytest.mark.parametrize("fmt", ["ros1", "mcap"])
def test_disjoint_rgb_and_depth_times_name_both_topics(tmp_path: Path, fmt: str) -> None:
    require(SEVENSCENES)
    t0 = 10**18
    name = "disjoint.bag" if fmt == "ros1" else "disjoint"
    log = _write_rgbd(tmp_path / name, fmt, [t0 + i * 10**8 for i in range(3)],
                      [t0 + 100 * 10**9 + i * 10**8 for i in range(3)])
    with pytest.raises(IngestError) as info:
        _ingest(log)
    message = str(info.value)
    assert "do not overlap" in message
    assert f"{RGB_TOPIC} spans [1000000000.000 s, 1000000000.200 s]" in message
    assert f"{DEPTH_TOPIC} spans [1000000100.000 s, 1000000100.200 s]" in message


def test_rgb_beside_but_not_within_tolerance_of_depth_fails(tmp_path: Path) -> None:
    require(SEVENSCENES)
    t0 = 10**18
    bag = _write_rgbd(tmp_path / "offset.bag", "ros1", [t0, t0 + 10**8],
                      [t0 + 5 * 10**7, t0 + 15 * 10**7])
    with pytest.raises(IngestError, match=r"within 20\.0 ms"):
        _ingest(bag)
    _ingest(bag, sync_tolerance_ms=60.0)


@pytest.mark.parametrize("fmt", ["ros1", "ros2", "mcap"])
def test_truncated_log_is_reported_as_truncated(
    tmp_path: Path, raw_bag: Path, fmt: str
) -> None:
    src = raw_bag if fmt == "ros1" else sevenscenes_to_log(
        SEVENSCENES, tmp_path / "log", fmt, with_tf=False, n_frames=N)  # type: ignore[arg-type]
    (data_file,) = [src] if src.is_file() else [p for p in src.iterdir() if p.suffix != ".yaml"]
    cut = tmp_path / f"cut{data_file.suffix}"
    cut.write_bytes(data_file.read_bytes()[: data_file.stat().st_size // 2])
    with pytest.raises(IngestError, match=r"truncated or corrupt log .*cut"):
        _ingest(cut)


def test_a_few_corrupt_messages_are_skipped_and_counted(tmp_path: Path, raw_bag: Path) -> None:
    bad = {(RGB_TOPIC, 2), (RGB_TOPIC, 7), (DEPTH_TOPIC, 4)}
    garbled = copy_ros1(raw_bag, tmp_path / "garbled.bag",
                        lambda topic, i, raw: raw[: len(raw) // 3] if (topic, i) in bad else raw)
    result = ingest_log(garbled, META, IngestOptions(), "fp")
    assert result.frames["frame_idx"].to_pylist() == [i for i in range(N) if i not in (2, 4, 7)]
    assert result.report.skipped == {
        f"corrupt:{RGB_TOPIC}": 2, f"corrupt:{DEPTH_TOPIC}": 1, "frames_with_corrupt_image": 3}


def test_garbled_jpeg_is_skipped(tmp_path: Path, compressed_bag: Path) -> None:
    topic = RGB_TOPIC + "/compressed"

    def garble(t: str, i: int, raw: bytes) -> bytes:
        if t != topic or i != 5:
            return raw
        data = bytearray(raw)
        start = data.find(b"\xff\xd8\xff")
        data[start: start + 600] = bytes(600)
        return bytes(data)

    result = ingest_log(copy_ros1(compressed_bag, tmp_path / "g.bag", garble), META,
                        IngestOptions(), "fp")
    assert 5 not in result.frames["frame_idx"].to_pylist()
    assert result.frames.num_rows == N - 1
    assert result.report.skipped[f"corrupt:{topic}"] == 1


def test_mostly_corrupt_topic_fails(tmp_path: Path, raw_bag: Path) -> None:
    garbled = copy_ros1(raw_bag, tmp_path / "bad.bag",
                        lambda t, i, raw: raw[:40] if t == DEPTH_TOPIC and i % 4 else raw)
    with pytest.raises(IngestError, match=rf"9 of 12 messages on {DEPTH_TOPIC} .* are corrupt"):
        _ingest(garbled)


def test_custom_message_bag_opens_and_reports_no_rgb_topic() -> None:
    bag = require(BAGS / "ouster_512x10_raw.bag")
    with pytest.raises(IngestError, match=r"no RGB topic in .*ouster_512x10_raw\.bag.*"
                                          r"/os_node0/lidar_packets \(ouster_ros/msg/PacketMsg\)"):
        _ingest(bag)


def test_two_rgb_topics_are_ambiguous_until_one_is_chosen(tmp_path: Path) -> None:
    require(SEVENSCENES)
    _, bgr, depth, _ = sevenscenes_frame(0)
    with LogWriter(tmp_path / "two.bag", "ros1") as log:
        for i in range(3):
            t = 10**18 + i * 10**8
            log.camera_info("/front/camera_info", t, "cam", 640, 480, 585, 585, 320, 240)
            log.image("/front/image", t, "cam", bgr)
            log.image("/back/image", t, "cam", bgr)
            log.depth("/front/depth", t, "cam", depth)
    with pytest.raises(IngestError, match=r"ambiguous RGB topic .*\['/back/image', '/front/image'\]"
                                          r"; choose one with --rgb-topic"):
        _ingest(tmp_path / "two.bag")
    result = ingest_log(tmp_path / "two.bag", META, IngestOptions(rgb_topic="/front/image"), "fp")
    assert result.report.topics["rgb"] == "/front/image"
    assert result.frames.num_rows == 3
    with pytest.raises(IngestError, match=r"topic /side/image is not in"):
        _ingest(tmp_path / "two.bag", rgb_topic="/side/image")


def test_ros1_bag_without_bag_suffix_is_named(tmp_path: Path, raw_bag: Path) -> None:
    renamed = tmp_path / "log.db"
    renamed.write_bytes(raw_bag.read_bytes())
    with pytest.raises(IngestError, match=r"log\.db is a ros1 log: rename it to end in \.bag"):
        _ingest(renamed)


def test_not_a_log() -> None:
    with pytest.raises(IngestError, match="is not a log"):
        _ingest(Path(__file__).parent)
    with pytest.raises(IngestError, match="does not exist"):
        _ingest(Path("/nonexistent/log.bag"))
