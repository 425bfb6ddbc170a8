"""Import an external crop dataset (robot crops + photos) as if a map had produced it."""

from tasks.import_crops.dataset import CropDatasetError, ImportedCrops, import_crop_dataset
from tasks.import_crops.degrade import degrade_like_robot
from tasks.import_crops.eth80 import make_eth80_crop_dataset

__all__ = [
    "CropDatasetError",
    "ImportedCrops",
    "degrade_like_robot",
    "import_crop_dataset",
    "make_eth80_crop_dataset",
]
