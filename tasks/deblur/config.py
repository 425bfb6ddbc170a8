"""Deblur stage options."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

DeblurMethod = Literal["none", "classical", "learned"]


class ClassicalConfig(BaseModel):
    """Unsharp masking whose strength follows the frame's blur score.

    amount = max_amount * clip(1 - blur_score / sharp_score, 0, 1): frames at or above
    sharp_score pass unchanged, blurrier frames are sharpened harder.
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    sigma: float = Field(default=2.0, gt=0, description="Gaussian sigma of the unsharp mask, px")
    max_amount: float = Field(default=0.6, ge=0)
    sharp_score: float = Field(
        default=600.0, gt=0, description="blur_score above which a frame counts as sharp"
    )


class LearnedConfig(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")

    weights_path: Path | None = Field(
        default=None, description="state_dict of DeblurNet saved with torch.save"
    )
    exported_path: Path | None = Field(
        default=None,
        description="torch.export program (.pt2) mapping Bx3xHxW float in [0,1] to the same shape",
    )
    tile: int | None = Field(default=None, ge=64, description="tile side in px; None: whole frame")
    tile_overlap: int = Field(default=32, ge=0)
    batch_size: int = Field(default=4, ge=1)
    device: str | None = Field(default=None, description="torch device; None: cuda if available")

    @model_validator(mode="after")
    def _one_source(self) -> LearnedConfig:
        if self.weights_path is not None and self.exported_path is not None:
            raise ValueError("give weights_path or exported_path, not both")
        if self.tile is not None and 2 * self.tile_overlap >= self.tile:
            raise ValueError("tile_overlap must be less than half the tile")
        return self


class DeblurConfig(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")

    method: DeblurMethod = "none"
    classical: ClassicalConfig = ClassicalConfig()
    learned: LearnedConfig = LearnedConfig()
