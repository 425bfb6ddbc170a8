"""Typestores for ROS1 and ROS2 with the message types bridgenav reads and writes."""

from __future__ import annotations

from functools import lru_cache

from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

TF_MESSAGE_DEF = "geometry_msgs/TransformStamped[] transforms"


@lru_cache(maxsize=4)
def typestore_for(ros1: bool) -> Typestore:
    """Noetic for ROS1 (with tf2_msgs/TFMessage registered, which it lacks), Humble else."""
    store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    if "tf2_msgs/msg/TFMessage" not in store.types:
        store.register(get_types_from_msg(TF_MESSAGE_DEF, "tf2_msgs/msg/TFMessage"))
    return store
