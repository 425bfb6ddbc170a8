"""Write robot logs with real ROS message types (used by the demo world and test fixtures)."""

from __future__ import annotations

from pathlib import Path
from types import TracebackType
from typing import Any, Literal

import numpy as np
from rosbags.rosbag1 import Writer as Ros1Writer
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Ros2Writer

from tasks.logs.typestores import typestore_for
from tasks.transforms import matrix_to_pose7

LogFormat = Literal["ros1", "ros2", "mcap"]


class LogWriter:
    """Context manager writing one log; connections are created on first use of a topic."""

    def __init__(self, path: Path, fmt: LogFormat) -> None:
        self.path = Path(path)
        self.fmt = fmt
        self.ros1 = fmt == "ros1"
        self.store = typestore_for(self.ros1)
        self._writer: Ros1Writer | Ros2Writer
        if self.ros1:
            self._writer = Ros1Writer(self.path)
        else:
            plugin = StoragePlugin.MCAP if fmt == "mcap" else StoragePlugin.SQLITE3
            self._writer = Ros2Writer(self.path, version=9, storage_plugin=plugin)
        self._conns: dict[str, Any] = {}
        self._seq: dict[str, int] = {}

    def __enter__(self) -> LogWriter:
        self._writer.open()
        return self

    def __exit__(
        self, et: type[BaseException] | None, ev: BaseException | None, tb: TracebackType | None
    ) -> None:
        self._writer.close()

    # -- message building -------------------------------------------------------------------
    def _t(self, name: str) -> Any:
        return self.store.types[name]

    def _stamp(self, stamp_ns: int) -> Any:
        cls = self._t("builtin_interfaces/msg/Time")
        return cls(sec=int(stamp_ns // 1_000_000_000), nanosec=int(stamp_ns % 1_000_000_000))

    def _header(self, topic: str, stamp_ns: int, frame_id: str) -> Any:
        cls = self._t("std_msgs/msg/Header")
        if self.ros1:
            seq = self._seq.get(topic, 0)
            self._seq[topic] = seq + 1
            return cls(seq=seq, stamp=self._stamp(stamp_ns), frame_id=frame_id)
        return cls(stamp=self._stamp(stamp_ns), frame_id=frame_id)

    def _write(self, topic: str, msgtype: str, stamp_ns: int, msg: Any) -> None:
        conn = self._conns.get(topic)
        if conn is None:
            conn = self._writer.add_connection(topic, msgtype, typestore=self.store)
            self._conns[topic] = conn
        data = (
            self.store.serialize_ros1(msg, msgtype) if self.ros1
            else self.store.serialize_cdr(msg, msgtype)
        )
        self._writer.write(conn, stamp_ns, data)

    def _transform(self, matrix: np.ndarray) -> Any:
        x, y, z, qx, qy, qz, qw = matrix_to_pose7(matrix)
        vec = self._t("geometry_msgs/msg/Vector3")(x=x, y=y, z=z)
        quat = self._t("geometry_msgs/msg/Quaternion")(x=qx, y=qy, z=qz, w=qw)
        return self._t("geometry_msgs/msg/Transform")(translation=vec, rotation=quat)

    # -- public message writers ----------------------------------------------------------------
    def camera_info(
        self, topic: str, stamp_ns: int, frame_id: str, width: int, height: int,
        fx: float, fy: float, cx: float, cy: float,
    ) -> None:
        k = np.array([fx, 0, cx, 0, fy, cy, 0, 0, 1], dtype=np.float64)
        r = np.eye(3).reshape(-1)
        p = np.array([fx, 0, cx, 0, 0, fy, cy, 0, 0, 0, 1, 0], dtype=np.float64)
        roi = self._t("sensor_msgs/msg/RegionOfInterest")(
            x_offset=0, y_offset=0, height=0, width=0, do_rectify=False
        )
        dist = np.zeros(5, dtype=np.float64)
        mats = {"D": dist, "K": k, "R": r, "P": p} if self.ros1 else {
            "d": dist, "k": k, "r": r, "p": p}
        msg = self._t("sensor_msgs/msg/CameraInfo")(
            header=self._header(topic, stamp_ns, frame_id), height=height, width=width,
            distortion_model="plumb_bob", binning_x=0, binning_y=0, roi=roi, **mats,
        )
        self._write(topic, "sensor_msgs/msg/CameraInfo", stamp_ns, msg)

    def _raw_image(
        self, topic: str, stamp_ns: int, frame_id: str, arr: np.ndarray, encoding: str
    ) -> None:
        arr = np.ascontiguousarray(arr)
        h, w = arr.shape[:2]
        msg = self._t("sensor_msgs/msg/Image")(
            header=self._header(topic, stamp_ns, frame_id), height=h, width=w,
            encoding=encoding, is_bigendian=0, step=arr.strides[0],
            data=arr.reshape(-1).view(np.uint8),
        )
        self._write(topic, "sensor_msgs/msg/Image", stamp_ns, msg)

    def image(self, topic: str, stamp_ns: int, frame_id: str, rgb: np.ndarray) -> None:
        if rgb.dtype != np.uint8 or rgb.ndim != 3 or rgb.shape[2] != 3:
            raise ValueError(f"image for {topic}: need uint8 HxWx3, got {rgb.dtype} {rgb.shape}")
        self._raw_image(topic, stamp_ns, frame_id, rgb, "rgb8")

    def depth(self, topic: str, stamp_ns: int, frame_id: str, depth_mm: np.ndarray) -> None:
        if depth_mm.dtype != np.uint16 or depth_mm.ndim != 2:
            raise ValueError(f"depth for {topic}: need uint16 HxW, got {depth_mm.dtype}")
        self._raw_image(topic, stamp_ns, frame_id, depth_mm.astype("<u2"), "16UC1")

    def compressed_image(
        self, topic: str, stamp_ns: int, frame_id: str, jpeg: bytes, fmt: str = "jpeg"
    ) -> None:
        msg = self._t("sensor_msgs/msg/CompressedImage")(
            header=self._header(topic, stamp_ns, frame_id), format=fmt,
            data=np.frombuffer(jpeg, dtype=np.uint8),
        )
        self._write(topic, "sensor_msgs/msg/CompressedImage", stamp_ns, msg)

    def compressed_depth(self, topic: str, stamp_ns: int, frame_id: str, png: bytes) -> None:
        """compressed_depth_image_transport layout: a 12-byte config header, then a 16-bit PNG."""
        header = np.zeros(12, dtype=np.uint8)  # format enum 0 (inverse depth off) + 2 floats
        msg = self._t("sensor_msgs/msg/CompressedImage")(
            header=self._header(topic, stamp_ns, frame_id), format="16UC1; compressedDepth png",
            data=np.concatenate([header, np.frombuffer(png, dtype=np.uint8)]),
        )
        self._write(topic, "sensor_msgs/msg/CompressedImage", stamp_ns, msg)

    def odometry(
        self, topic: str, stamp_ns: int, frame_id: str, child_frame_id: str, pose: np.ndarray
    ) -> None:
        x, y, z, qx, qy, qz, qw = matrix_to_pose7(pose)
        pt = self._t("geometry_msgs/msg/Point")(x=x, y=y, z=z)
        q = self._t("geometry_msgs/msg/Quaternion")(x=qx, y=qy, z=qz, w=qw)
        pwc = self._t("geometry_msgs/msg/PoseWithCovariance")(
            pose=self._t("geometry_msgs/msg/Pose")(position=pt, orientation=q),
            covariance=np.zeros(36, dtype=np.float64),
        )
        zero = self._t("geometry_msgs/msg/Vector3")(x=0.0, y=0.0, z=0.0)
        twc = self._t("geometry_msgs/msg/TwistWithCovariance")(
            twist=self._t("geometry_msgs/msg/Twist")(linear=zero, angular=zero),
            covariance=np.zeros(36, dtype=np.float64),
        )
        msg = self._t("nav_msgs/msg/Odometry")(
            header=self._header(topic, stamp_ns, frame_id), child_frame_id=child_frame_id,
            pose=pwc, twist=twc,
        )
        self._write(topic, "nav_msgs/msg/Odometry", stamp_ns, msg)

    def tf(
        self, stamp_ns: int, transforms: list[tuple[str, str, np.ndarray]], static: bool = False
    ) -> None:
        topic = "/tf_static" if static else "/tf"
        items = [
            self._t("geometry_msgs/msg/TransformStamped")(
                header=self._header(topic, stamp_ns, parent), child_frame_id=child,
                transform=self._transform(m),
            )
            for parent, child, m in transforms
        ]
        msg = self._t("tf2_msgs/msg/TFMessage")(transforms=items)
        self._write(topic, "tf2_msgs/msg/TFMessage", stamp_ns, msg)

    def pointcloud(self, topic: str, stamp_ns: int, frame_id: str, xyz: np.ndarray) -> None:
        pts = np.ascontiguousarray(xyz, dtype="<f4").reshape(-1, 3)
        field = self._t("sensor_msgs/msg/PointField")
        fields = [field(name=n, offset=4 * i, datatype=7, count=1) for i, n in enumerate("xyz")]
        msg = self._t("sensor_msgs/msg/PointCloud2")(
            header=self._header(topic, stamp_ns, frame_id), height=1, width=len(pts),
            fields=fields, is_bigendian=False, point_step=12, row_step=12 * len(pts),
            data=pts.reshape(-1).view(np.uint8), is_dense=True,
        )
        self._write(topic, "sensor_msgs/msg/PointCloud2", stamp_ns, msg)
