"""Segmentation of RGB-D frames into object candidates (geometric by default, FastSAM optional)."""

from tasks.segment.config import SegmentConfig
from tasks.segment.labels_io import labels_to_png, png_to_labels
from tasks.segment.segmenter import Segmenter, segment_frame

__all__ = ["SegmentConfig", "Segmenter", "labels_to_png", "png_to_labels", "segment_frame"]
