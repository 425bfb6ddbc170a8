"""Image encoders for retrieval: EfficientNet-Lite0 (ImageNet wheel weights), ResNet-18/50."""

from tasks.encoders.base import BACKBONES, BackboneName, Encoder
from tasks.encoders.build import build_encoder, lite0_weights_path, load_trained_encoder
from tasks.encoders.checkpoints import CheckpointError
from tasks.encoders.embed import PHOTO_SCALES, embed_images, embed_photos
from tasks.encoders.preprocess import Image, preprocess

__all__ = [
    "BACKBONES",
    "PHOTO_SCALES",
    "BackboneName",
    "CheckpointError",
    "Encoder",
    "Image",
    "build_encoder",
    "embed_images",
    "embed_photos",
    "lite0_weights_path",
    "load_trained_encoder",
    "preprocess",
]
