"""Deblur stage: blur scoring, classical and learned deblurring of RGB frames."""

from tasks.deblur.blur_score import blur_score, select_sharpest
from tasks.deblur.config import ClassicalConfig, DeblurConfig, DeblurMethod, LearnedConfig
from tasks.deblur.deblurrer import Deblurrer, deblur_batch, make_deblurrer
from tasks.deblur.synthesis import synthesize_pairs
from tasks.deblur.train import DeblurTrainResult, train_deblur_net

__all__ = [
    "ClassicalConfig",
    "DeblurConfig",
    "DeblurMethod",
    "DeblurTrainResult",
    "Deblurrer",
    "LearnedConfig",
    "blur_score",
    "deblur_batch",
    "make_deblurrer",
    "select_sharpest",
    "synthesize_pairs",
    "train_deblur_net",
]
