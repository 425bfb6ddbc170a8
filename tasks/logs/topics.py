"""Choose the RGB, depth, camera-info, odometry, LiDAR and TF topics of a log by type and name."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import PurePosixPath

from rosbags.interfaces import Connection

from tasks.logs.decode import DEPTH_ENCODINGS, RGB_ENCODINGS, is_compressed_depth
from tasks.logs.errors import IngestError
from tasks.logs.reader import LogReader

IMAGE = "sensor_msgs/msg/Image"
COMPRESSED = "sensor_msgs/msg/CompressedImage"
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
ODOMETRY = "nav_msgs/msg/Odometry"
POINTCLOUD = "sensor_msgs/msg/PointCloud2"
TF_TYPES = ("tf2_msgs/msg/TFMessage", "tf/msg/tfMessage")
STATIC_TF_TOPIC = "tf_static"


@dataclass(frozen=True)
class TopicOverrides:
    rgb: str | None = None
    depth: str | None = None
    camera_info: str | None = None
    odom: str | None = None
    lidar: str | None = None


@dataclass(frozen=True)
class ImageTopic:
    topic: str
    msgtype: str
    encoding: str  # Image encoding, or CompressedImage format

    @property
    def compressed(self) -> bool:
        return self.msgtype == COMPRESSED

    @property
    def is_depth(self) -> bool:
        if self.compressed:
            return is_compressed_depth(self.encoding)
        return self.encoding in DEPTH_ENCODINGS

    @property
    def is_rgb(self) -> bool:
        if self.compressed:
            return not is_compressed_depth(self.encoding)
        return self.encoding in RGB_ENCODINGS

    def describe(self) -> str:
        return f"{self.topic} ({self.msgtype.rsplit('/', 1)[-1]} {self.encoding or '?'})"


@dataclass(frozen=True)
class ChosenTopics:
    rgb: ImageTopic
    depth: ImageTopic
    camera_info: str | None
    odom: str | None
    lidar: str | None
    tf: tuple[str, ...] = field(default=())
    tf_static: tuple[str, ...] = field(default=())

    def as_dict(self) -> dict[str, str | None]:
        return {
            "rgb": self.rgb.topic, "depth": self.depth.topic, "camera_info": self.camera_info,
            "odom": self.odom, "lidar": self.lidar,
            "tf": ",".join(self.tf) or None, "tf_static": ",".join(self.tf_static) or None,
        }


def _pick(
    role: str, candidates: Sequence[str], keywords: Sequence[str], log: str, flag: str
) -> str | None:
    """The single candidate; among several, those whose name has a keyword; else ambiguous."""
    if len(candidates) <= 1:
        return candidates[0] if candidates else None
    preferred = [c for c in candidates if any(k in c.lower() for k in keywords)]
    if len(preferred) == 1:
        return preferred[0]
    raise IngestError(
        f"ambiguous {role} topic in {log}: candidates {sorted(candidates)}; choose one with {flag}"
    )


def _namespace(topic: str) -> str:
    return str(PurePosixPath(topic).parent)


def _image_topics(reader: LogReader, conns: dict[str, list[Connection]]) -> list[ImageTopic]:
    out = []
    for topic, group in conns.items():
        msgtype = group[0].msgtype
        if msgtype not in (IMAGE, COMPRESSED):
            continue
        msg = reader.first_message(group[0])
        encoding = "" if msg is None else str(msg.encoding if msgtype == IMAGE else msg.format)
        out.append(ImageTopic(topic, msgtype, encoding))
    return out


def _override(name: str | None, conns: dict[str, list[Connection]], log: str) -> str | None:
    if name is not None and name not in conns:
        raise IngestError(f"topic {name} is not in {log}; topics: {sorted(conns)}")
    return name


def choose_topics(reader: LogReader, overrides: TopicOverrides) -> ChosenTopics:
    log = str(reader.path)
    conns: dict[str, list[Connection]] = {}
    for c in reader.connections:
        conns.setdefault(c.topic, []).append(c)
    described = ", ".join(f"{t} ({g[0].msgtype})" for t, g in sorted(conns.items())) or "none"
    images = _image_topics(reader, conns)
    by_topic = {i.topic: i for i in images}
    listed = ", ".join(i.describe() for i in images) or "none"

    rgb_name = _override(overrides.rgb, conns, log) or _pick(
        "RGB", [i.topic for i in images if i.is_rgb and "depth" not in i.topic.lower()]
        or [i.topic for i in images if i.is_rgb], ("color", "rgb"), log, "--rgb-topic")
    if rgb_name is None:
        raise IngestError(f"no RGB topic in {log}; image topics found: {listed}; "
                          f"topics: {described}")
    depth_name = _override(overrides.depth, conns, log) or _pick(
        "depth", [i.topic for i in images if i.is_depth], ("depth",), log, "--depth-topic")
    if depth_name is None:
        raise IngestError(f"no depth topic in {log}; image topics found: {listed}")
    for name in (rgb_name, depth_name):
        if name not in by_topic:
            raise IngestError(f"topic {name} in {log} is {conns[name][0].msgtype}, "
                              "not an Image or CompressedImage")

    def of_type(types: Sequence[str]) -> list[str]:
        return sorted(t for t, g in conns.items() if g[0].msgtype in types)

    infos = of_type((CAMERA_INFO,))
    same_ns = [t for t in infos if _namespace(t) == _namespace(rgb_name)]
    info_name = _override(overrides.camera_info, conns, log) or _pick(
        "camera info", same_ns or infos, ("color", "rgb"), log, "--camera-info-topic")
    odom_name = _override(overrides.odom, conns, log) or _pick(
        "odometry", of_type((ODOMETRY,)), ("odom",), log, "--odom-topic")
    lidar_name = _override(overrides.lidar, conns, log) or _pick(
        "LiDAR", of_type((POINTCLOUD,)), ("lidar", "velodyne", "points", "ouster"), log,
        "--lidar-topic")
    tfs = of_type(TF_TYPES)
    static = tuple(t for t in tfs if t.strip("/").endswith(STATIC_TF_TOPIC))
    return ChosenTopics(
        rgb=by_topic[rgb_name], depth=by_topic[depth_name], camera_info=info_name,
        odom=odom_name, lidar=lidar_name,
        tf=tuple(t for t in tfs if t not in static), tf_static=static,
    )
