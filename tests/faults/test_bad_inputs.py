"""Bad logs and photo folders: each gives an error naming the file or topic, or a counted skip
with every other frame kept and downstream stages still running.

Covered elsewhere and not repeated: truncated logs of each format, garbled messages, mostly
corrupt topics, missing RGB or depth topics, ambiguous topics, RGB and depth clocks that do not
overlap or sit beyond the sync tolerance (tests/test_ingest_errors.py); EXIF-rotated, CMYK,
16-bit, alpha, 50 Mpx (and bomb), zero-byte and non-image photos, names and links escaping the
photo folder (tests/test_photos.py).
"""

from __future__ import annotations

import shutil
import struct
from collections.abc import Callable, Iterator
from pathlib import Path

import cv2
import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pytest
from ingest_fixtures import SEVENSCENES, require, sevenscenes_frame
from PIL import Image
from rosbags.rosbag1 import Reader as Ros1Reader
from rosbags.rosbag1 import Writer as Ros1Writer

from flows.run import run_flow
from tasks.frame_codec import decode_depth_m
from tasks.ingest import IngestError, IngestOptions, IngestResult, LogMeta, ingest_log
from tasks.logs.fixtures import DEPTH_TOPIC, RGB_TOPIC, sevenscenes_to_log
from tasks.logs.manifest import LogEntry
from tasks.logs.writer import LogWriter
from tasks.photos import PhotoError
from tasks.photos.task import photos_add_task
from tasks.warehouse.store import read_partition, read_table

META = LogMeta("robot1", "kitchen", "log1")
T0 = 10**18
N = 6
BAD = 2  # the frame index that gets the bad message
Write = Callable[[LogWriter, int, int], None]  # writes frame i's message at stamp t
Frame0 = tuple[bytes, np.ndarray, np.ndarray]  # JPEG, RGB pixels, depth (mm) of a real frame


def _ingest(path: Path) -> IngestResult:
    return ingest_log(path, META, IngestOptions(), fingerprint="fp")


def _log(path: Path, rgb: Write, depth: Write, tf: Write | None = None, n: int = N) -> Path:
    with LogWriter(path, "ros1") as log:
        for i in range(n):
            t = T0 + i * 10**8
            if tf is not None:
                tf(log, i, t)
            log.camera_info("/camera/rgb/camera_info", t, "cam", 640, 480, 585, 585, 320, 240)
            rgb(log, i, t)
            depth(log, i, t)
    return path


@pytest.fixture(scope="module")
def frame0() -> Frame0:
    require(SEVENSCENES)
    jpeg, bgr, depth, _ = sevenscenes_frame(0)
    return jpeg, cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), depth


def _empty_cases(frame0: Frame0) -> dict[str, tuple[Write, Write, str]]:
    """Case -> (RGB writer, depth writer, topic of the bad message)."""
    jpeg, rgb, depth = frame0
    png = cv2.imencode(".png", depth)[1].tobytes()

    def raw_rgb(log: LogWriter, i: int, t: int) -> None:
        log.image(RGB_TOPIC, t, "cam", rgb if i != BAD else np.zeros((0, 0, 3), np.uint8))

    def jpeg_rgb(log: LogWriter, i: int, t: int) -> None:
        log.compressed_image(RGB_TOPIC + "/compressed", t, "cam", jpeg if i != BAD else b"")

    def raw_depth(log: LogWriter, i: int, t: int) -> None:
        log.depth(DEPTH_TOPIC, t, "cam", depth if i != BAD else np.zeros((0, 0), np.uint16))

    def png_depth(log: LogWriter, i: int, t: int) -> None:
        log.compressed_depth(DEPTH_TOPIC + "/compressedDepth", t, "cam", png if i != BAD else b"")

    return {
        "rgb 0x0": (raw_rgb, _good_depth(depth), RGB_TOPIC),
        "rgb 0 bytes": (jpeg_rgb, _good_depth(depth), RGB_TOPIC + "/compressed"),
        "depth 0x0": (_good_rgb(rgb), raw_depth, DEPTH_TOPIC),
        "depth 0 bytes": (_good_rgb(rgb), png_depth, DEPTH_TOPIC + "/compressedDepth"),
    }


def _good_rgb(rgb: np.ndarray) -> Write:
    return lambda log, i, t: log.image(RGB_TOPIC, t, "cam", rgb)


def _good_depth(depth: np.ndarray) -> Write:
    return lambda log, i, t: log.depth(DEPTH_TOPIC, t, "cam", depth)


@pytest.mark.parametrize("case", ["rgb 0x0", "rgb 0 bytes", "depth 0x0", "depth 0 bytes"])
def test_empty_image_messages_are_skipped_and_counted(
    tmp_path: Path, frame0: Frame0, case: str
) -> None:
    rgb, depth, topic = _empty_cases(frame0)[case]
    result = _ingest(_log(tmp_path / "empty.bag", rgb, depth))
    assert result.frames["frame_idx"].to_pylist() == [i for i in range(N) if i != BAD]
    assert result.report.skipped == {f"corrupt:{topic}": 1, "frames_with_corrupt_image": 1}


def test_zero_byte_images_in_a_frame_folder_are_skipped_and_counted(tmp_path: Path) -> None:
    src = require(SEVENSCENES)
    folder = tmp_path / "scenes"
    folder.mkdir()
    shutil.copy(src / "camera-intrinsics.txt", folder)
    for i in range(N):
        for suffix in ("color.jpg", "depth.png", "pose.txt"):
            shutil.copy(src / f"frame-{i:06d}.{suffix}", folder)
    (folder / "frame-000002.color.jpg").write_bytes(b"")
    (folder / "frame-000004.depth.png").write_bytes(b"")
    result = _ingest(folder)
    assert result.frames["frame_idx"].to_pylist() == [0, 1, 3, 5]
    assert result.report.skipped == {"corrupt:DecodeError": 2}


def _ros1_chunks(data: bytes) -> Iterator[tuple[bytes, int, int]]:
    """(compression, data offset, data length) of every chunk record of a ROS1 bag."""
    pos = len(b"#ROSBAG V2.0\n")
    while pos < len(data):
        (header_len,) = struct.unpack_from("<I", data, pos)
        fields, i = {}, pos + 4
        while i < pos + 4 + header_len:
            (field_len,) = struct.unpack_from("<I", data, i)
            key, _, value = data[i + 4 : i + 4 + field_len].partition(b"=")
            fields[key] = value
            i += 4 + field_len
        (data_len,) = struct.unpack_from("<I", data, i)
        if fields[b"op"] == b"\x05":
            yield fields[b"compression"], i + 4, data_len
        pos = i + 4 + data_len


def _mcap_chunks(data: bytes) -> Iterator[tuple[bytes, int, int]]:
    """('', content offset, content length) of every Chunk record (opcode 0x06) of an MCAP."""
    pos = 8  # magic
    while pos + 9 <= len(data):
        op, length = data[pos], struct.unpack_from("<Q", data, pos + 1)[0]
        if op == 0x06:
            yield b"", pos + 9, length
        if op == 0x02:  # footer
            return
        pos += 9 + length


def _garble(src: Path, dst: Path, at: float, n: int) -> None:
    """Overwrite ``n`` bytes at fraction ``at`` of the first chunk with seeded noise."""
    data = bytearray(src.read_bytes())
    chunks = _mcap_chunks if src.suffix == ".mcap" else _ros1_chunks
    _, start, length = next(chunks(bytes(data)))
    offset = start + int(length * at)
    data[offset : offset + n] = np.random.default_rng(0).integers(0, 256, n, np.uint8).tobytes()
    dst.write_bytes(bytes(data))


def _recompressed(src: Path, dst: Path, fmt: Ros1Writer.CompressionFormat) -> Path:
    with Ros1Reader(src) as reader:
        writer = Ros1Writer(dst)
        writer.set_compression(fmt)
        writer.open()
        conns = {c.id: writer.add_connection(c.topic, c.msgtype, msgdef=c.msgdef.data,
                                             md5sum=c.digest) for c in reader.connections}
        for conn, stamp, raw in reader.messages():
            writer.write(conns[conn.id], stamp, raw)
        writer.close()
    return dst


@pytest.fixture(scope="module")
def chunked_logs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    src = require(SEVENSCENES)
    d = tmp_path_factory.mktemp("chunked")
    plain = sevenscenes_to_log(src, d / "plain.bag", "ros1", with_tf=True, n_frames=8,
                               compressed=True)
    mcap_dir = sevenscenes_to_log(src, d / "mcap", "mcap", with_tf=True, n_frames=8,
                                  compressed=True)
    return {
        "ros1": plain,
        "ros1-bz2": _recompressed(plain, d / "bz2.bag", Ros1Writer.CompressionFormat.BZ2),
        "ros1-lz4": _recompressed(plain, d / "lz4.bag", Ros1Writer.CompressionFormat.LZ4),
        "mcap": mcap_dir,
    }


# (log, where in the first chunk, bytes garbled, expected: "error" or the frame skipped)
CHUNK_CASES = [
    ("ros1", 0.25, 4096, "error"),  # spans record headers: the chunk cannot be parsed
    ("ros1", 0.5, 64, 3),  # inside one depth image's bytes
    ("ros1-bz2", 0.5, 64, "error"),  # the bz2 stream no longer decompresses
    ("ros1-lz4", 0.5, 64, 3),  # lz4 frames carry no checksum: damage reaches the image
    ("mcap", 0.5, 64, 3),
]


@pytest.mark.parametrize(("log", "at", "n", "expected"), CHUNK_CASES,
                         ids=[f"{c[0]}-{c[1]}-{c[2]}" for c in CHUNK_CASES])
def test_a_corrupt_chunk_is_named_or_its_frame_skipped(
    tmp_path: Path, chunked_logs: dict[str, Path], log: str, at: float, n: int,
    expected: str | int,
) -> None:
    src = chunked_logs[log]
    if src.is_dir():  # a ROS2 bag folder: garble its .mcap file, keep metadata.yaml
        bad = shutil.copytree(src, tmp_path / "bad")
        (data_file,) = bad.glob("*.mcap")
        _garble(src / data_file.name, data_file, at, n)
    else:
        bad = tmp_path / f"bad{src.suffix}"
        _garble(src, bad, at, n)
    if expected == "error":
        with pytest.raises(IngestError, match=rf"truncated or corrupt log .*{bad.name}"):
            _ingest(bad)
        return
    result = _ingest(bad)
    assert result.frames["frame_idx"].to_pylist() == [i for i in range(8) if i != expected]
    assert result.report.skipped["frames_with_corrupt_image"] == 1
    assert sum(v for k, v in result.report.skipped.items() if k.startswith("corrupt:")) == 1


def test_a_log_without_camera_info_names_the_topic(
    tmp_path: Path, frame0: Frame0
) -> None:
    _, rgb, depth = frame0
    with LogWriter(tmp_path / "nocam.bag", "ros1") as log:
        for i in range(3):
            log.image(RGB_TOPIC, T0 + i * 10**8, "cam", rgb)
            log.depth(DEPTH_TOPIC, T0 + i * 10**8, "cam", depth)
    with pytest.raises(IngestError, match=rf"no camera info for {RGB_TOPIC} in .*nocam\.bag "
                                          r"\(CameraInfo topics: none\); pass --intrinsics"):
        _ingest(tmp_path / "nocam.bag")


def test_tf_on_another_clock_keeps_the_frames_and_counts_them(
    tmp_path: Path, frame0: Frame0
) -> None:
    _, rgb, depth = frame0

    def late_tf(log: LogWriter, i: int, t: int) -> None:  # TF stamped 100 s after the images
        log.tf(t + 100 * 10**9, [("world", "cam", np.eye(4))])

    result = _ingest(_log(tmp_path / "late.bag", _good_rgb(rgb), _good_depth(depth), late_tf))
    assert result.frames.num_rows == N
    assert result.report.skipped == {"no_pose_within_tolerance": N}
    assert result.frames["odom_pose"].null_count == N


ZERO_DEPTH = (2, 3)
NAN_DEPTH = 5  # every pixel NaN; the other frames are 32FC1 metres with NaN holes


def _depth_log(path: Path, with_tf: bool) -> Path:
    with LogWriter(path, "ros1") as log:
        for i in range(10):
            jpeg, _, depth, pose = sevenscenes_frame(3 * i)
            t = T0 + i * 10**8
            if with_tf:
                log.tf(t, [("world", "cam", pose)])
            log.camera_info("/camera/rgb/camera_info", t, "cam", 640, 480, 585, 585, 320, 240)
            log.compressed_image(RGB_TOPIC + "/compressed", t, "cam", jpeg)
            if i in ZERO_DEPTH:
                log.depth(DEPTH_TOPIC, t, "cam", np.zeros_like(depth))
                continue
            metres = np.where(depth > 0, depth / 1000.0, np.nan).astype("<f4")
            if i == NAN_DEPTH:
                metres[:] = np.nan
            # LogWriter.depth writes 16UC1; float depth goes through its raw-image writer
            log._raw_image(DEPTH_TOPIC, t, "cam", metres, "32FC1")
    return path


@pytest.mark.slow
@pytest.mark.parametrize("with_tf", [True, False], ids=["tf-poses", "rgbd-odometry"])
def test_zero_and_nan_depth_frames_are_kept_through_the_pipeline(
    tmp_path: Path, with_tf: bool
) -> None:
    require(SEVENSCENES)
    entry = LogEntry(_depth_log(tmp_path / "depth.bag", with_tf), "robot1", "home", "log")
    summary = run_flow(warehouse=tmp_path / "wh", logs=[entry], progress=False)
    log = summary["logs"]["log"]
    assert log["ingest"]["skipped"] == {}
    values = {"env_id": "home", "log_id": "log"}
    frames = read_partition(tmp_path / "wh", "frames", values).sort_by("frame_idx")
    assert frames.num_rows == 10
    for i, data in enumerate(frames["depth_mm"].to_pylist()):  # NaN is stored as "no reading"
        depthless = not decode_depth_m(data, (480, 640)).any()
        assert depthless == (i in (*ZERO_DEPTH, NAN_DEPTH)), i
    poses = read_partition(tmp_path / "wh", "poses", values)
    assert poses.num_rows == 10
    if not with_tf:  # RGB-D odometry cannot register the depthless frames: counted, kept
        assert log["poses"]["method"] == "rgbd_odometry"
        assert log["poses"]["n_failed_steps"] >= len(ZERO_DEPTH) + 1
    segments = read_partition(tmp_path / "wh", "segments", {**values, "deblur": "none"})
    assert segments.num_rows == 10
    assert summary["maps"]["home"]["instances"] > 0
    crops = read_table(tmp_path / "wh", "crops")
    assert crops.num_rows > 0
    depthless = pa.array([*ZERO_DEPTH, NAN_DEPTH], pa.int32())
    assert pc.sum(pc.invert(pc.is_in(crops["frame_idx"], value_set=depthless))).as_py() > 0


def test_a_photo_folder_with_a_bad_file_is_refused_whole_and_nothing_is_lost(
    tmp_path: Path,
) -> None:
    wh, good, bad = tmp_path / "wh", tmp_path / "good", tmp_path / "bad"
    for folder in (good, bad):
        (folder / "train" / "mug").mkdir(parents=True)
        Image.new("RGB", (32, 24), (200, 30, 30)).save(folder / "train" / "mug" / "a.png")
    Image.new("RGB", (32, 24), (30, 200, 30)).save(bad / "train" / "mug" / "b.png")
    (bad / "train" / "mug" / "c.jpg").write_bytes(b"")
    assert photos_add_task.fn(wh, "home", good)["added"] == 1
    before = read_table(wh, "photos")
    with pytest.raises(PhotoError, match=r"c\.jpg.*empty"):
        photos_add_task.fn(wh, "home", bad)
    after = read_table(wh, "photos")
    assert after.num_rows == 1
    assert after["photo_id"].to_pylist() == before["photo_id"].to_pylist()
