"""Open ROS1 .bag, ROS2 .db3 and .mcap logs with rosbags' AnyReader; errors name the log."""

from __future__ import annotations

import struct
from collections.abc import Collection, Iterator
from pathlib import Path
from types import TracebackType
from typing import Any

from rosbags.highlevel import AnyReader
from rosbags.interfaces import Connection

from tasks.logs.errors import IngestError
from tasks.logs.typestores import typestore_for

PEEK_TRIES = 10


def header_stamp_ns(raw: bytes, ros1: bool) -> int:
    """Stamp of a message whose first field is std_msgs/Header, read without deserialising.

    ROS1: uint32 seq, uint32 sec, uint32 nsec. CDR: 4-byte encapsulation header (byte 1 odd for
    little endian), int32 sec, uint32 nanosec.
    """
    if len(raw) < 12:
        return 0
    if ros1:
        sec, nsec = struct.unpack_from("<II", raw, 4)
    else:
        sec, nsec = struct.unpack_from("<iI" if raw[1] & 1 else ">iI", raw, 4)
    return int(sec) * 1_000_000_000 + int(nsec)


def message_stamp_ns(msg: Any, bag_ns: int) -> int:
    """Header stamp of a deserialised message, or the bag's receive time where it is zero."""
    stamp = msg.header.stamp
    ns = int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)
    return ns or bag_ns


class LogReader:
    """A rosbags AnyReader over one log; deserialisation errors raise, corruption is wrapped."""

    def __init__(self, path: Path, kind: str) -> None:
        self.path = path
        self.ros1 = kind == "ros1"
        if self.ros1 != (path.suffix == ".bag"):  # rosbags picks ROS1 or ROS2 by the suffix
            want = "to end in .bag" if self.ros1 else "so that it does not end in .bag"
            raise IngestError(f"{path} is a {kind} log: rename it {want}")
        try:
            self._reader = AnyReader([path], default_typestore=typestore_for(self.ros1))
            self._reader.open()
        except Exception as exc:  # rosbags raises many types for a damaged file
            raise IngestError(f"truncated or corrupt log {path}: {exc}") from exc

    def __enter__(self) -> LogReader:
        return self

    def __exit__(
        self, et: type[BaseException] | None, ev: BaseException | None, tb: TracebackType | None
    ) -> None:
        self._reader.close()

    @property
    def connections(self) -> list[Connection]:
        return list(self._reader.connections)

    def messages(
        self, connections: Collection[Connection]
    ) -> Iterator[tuple[Connection, int, bytes]]:
        """(connection, bag time ns, raw bytes) in bag time order."""
        if not connections:
            return
        try:
            yield from self._reader.messages(connections=connections)
        except Exception as exc:
            raise IngestError(f"truncated or corrupt log {self.path}: {exc}") from exc

    def deserialize(self, raw: bytes, msgtype: str) -> Any:
        return self._reader.deserialize(raw, msgtype)

    def first_message(self, connection: Connection) -> Any | None:
        """The first message of a topic that deserialises, to look at its encoding."""
        for tries, (_, _, raw) in enumerate(self.messages([connection])):
            try:
                return self.deserialize(raw, connection.msgtype)
            except Exception:
                if tries >= PEEK_TRIES:
                    break
        return None
