"""Training inputs: robot crops and user photos with their map-instance ids."""

from __future__ import annotations

from dataclasses import dataclass

from tasks.encoders import Image

InstanceId = int | str


@dataclass(frozen=True)
class TrainData:
    """`photos` holds only training photos; the caller has already applied `shots`."""

    crops: list[Image]
    crop_instances: list[InstanceId]
    photos: list[Image]
    photo_instances: list[InstanceId]

    def __post_init__(self) -> None:
        if len(self.crops) != len(self.crop_instances):
            raise ValueError("crops and crop_instances differ in length")
        if len(self.photos) != len(self.photo_instances):
            raise ValueError("photos and photo_instances differ in length")
        if not self.crops:
            raise ValueError("no robot crops to train on")
        stray = set(self.photo_instances) - set(self.crop_instances)
        if stray:
            raise ValueError(f"photos of instances without robot crops: {sorted(map(str, stray))}")

    def class_ids(self) -> list[InstanceId]:
        """Instance ids in classifier order (first appearance among the crops)."""
        return list(dict.fromkeys(self.crop_instances))
