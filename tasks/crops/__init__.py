"""Object crops cut from frames by ray-cast instance masks."""

from tasks.crops.boxes import CropBox, boxes_from_mask, encode_jpeg, square_crop
from tasks.crops.select import crop_score, select_best

__all__ = ["CropBox", "boxes_from_mask", "crop_score", "encode_jpeg", "select_best", "square_crop"]
