"""Network deblurring of uint8 RGB frames: batching, optional tiling, device placement."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch

from tasks.deblur.config import LearnedConfig

ImageModule = Callable[[torch.Tensor], torch.Tensor]


def _run_tiled(module: ImageModule, x: torch.Tensor, tile: int, overlap: int) -> torch.Tensor:
    """Each tile's core comes from a window `overlap` px larger on every side, hiding seams."""
    height, width = x.shape[-2:]
    if height <= tile and width <= tile:
        return module(x)
    out = torch.empty_like(x)
    step = tile - 2 * overlap
    for y in range(0, height, step):
        for x0 in range(0, width, step):
            y_lo, x_lo = max(0, y - overlap), max(0, x0 - overlap)
            y_hi, x_hi = min(height, y + step + overlap), min(width, x0 + step + overlap)
            window = x[..., y_lo:y_hi, x_lo:x_hi]
            restored = module(window)
            core_h, core_w = min(step, height - y), min(step, width - x0)
            out[..., y : y + core_h, x0 : x0 + core_w] = restored[
                ..., y - y_lo : y - y_lo + core_h, x0 - x_lo : x0 - x_lo + core_w
            ]
    return out


class NetworkDeblurrer:
    """Applies a module on `device`, in inference mode, mapping Bx3xHxW in [0, 1] to the same."""

    def __init__(
        self, module: torch.nn.Module, config: LearnedConfig, device: torch.device
    ) -> None:
        self.module = module
        self.config = config
        self.device = device

    def __call__(self, rgb: np.ndarray) -> np.ndarray:
        return self.batch([rgb])[0]

    def batch(self, frames: list[np.ndarray]) -> list[np.ndarray]:
        """Runs consecutive frames of equal shape together, batch_size at a time."""
        results: list[np.ndarray] = []
        chunk: list[np.ndarray] = []
        for frame in frames:
            if chunk and (len(chunk) == self.config.batch_size or frame.shape != chunk[0].shape):
                results.extend(self._forward(chunk))
                chunk = []
            chunk.append(frame)
        if chunk:
            results.extend(self._forward(chunk))
        return results

    @torch.inference_mode()
    def _forward(self, chunk: list[np.ndarray]) -> list[np.ndarray]:
        x = torch.from_numpy(np.stack(chunk)).to(self.device).permute(0, 3, 1, 2)
        x = x.float().div_(255.0)
        if self.config.tile is None:
            y = self.module(x)
        else:
            y = _run_tiled(self.module, x, self.config.tile, self.config.tile_overlap)
        out = y.clamp_(0.0, 1.0).mul_(255.0).round_().to(torch.uint8)
        return list(out.permute(0, 2, 3, 1).cpu().numpy())
