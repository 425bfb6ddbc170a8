"""Fine-tuning of retrieval encoders: CrossIA, SimView, CrossIA + DANN."""

from tasks.train.config import AugmentConfig, DannConfig, Method, TrainConfig
from tasks.train.data import InstanceId, TrainData
from tasks.train.loop import train_encoder
from tasks.train.result import EpochLosses, TrainResult

__all__ = [
    "AugmentConfig",
    "DannConfig",
    "EpochLosses",
    "InstanceId",
    "Method",
    "TrainConfig",
    "TrainData",
    "TrainResult",
    "train_encoder",
]
