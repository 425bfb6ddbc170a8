"""Retrieval embeddings: L2-normalised pooled backbone features."""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F
from numpy.typing import NDArray
from tqdm import tqdm

from tasks.encoders.base import Encoder
from tasks.encoders.preprocess import Image, preprocess
from tasks.torch_runtime import device as default_device


def embed_images(
    encoder: Encoder,
    images: list[Image],
    size: int = 224,
    batch_size: int = 64,
    device: torch.device | None = None,
    progress: bool = False,
) -> NDArray[np.float32]:
    """N x D float32, unit rows; eval-time preprocessing (short side, centre crop) at `size`."""
    target = device or default_device()
    encoder = encoder.to(target).eval()
    encoder.to(memory_format=torch.channels_last)  # type: ignore[call-overload]
    out = np.empty((len(images), encoder.feature_dim), dtype=np.float32)
    starts = range(0, len(images), batch_size)
    with torch.inference_mode(), torch.autocast(target.type, enabled=target.type == "cuda"):
        for start in tqdm(starts, desc="embed", disable=not progress):
            batch = preprocess(images[start : start + batch_size], size, train=False)
            batch = batch.to(target).contiguous(memory_format=torch.channels_last)
            feats = F.normalize(encoder(batch).float(), dim=1)
            out[start : start + len(batch)] = feats.cpu().numpy()
    return out
