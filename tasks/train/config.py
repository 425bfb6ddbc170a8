"""Fine-tuning hyper-parameters (pydantic, so the model registry can store them as JSON)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field

from tasks.encoders import PHOTO_SCALES, BackboneName
from tasks.encoders.preprocess import EVAL_RESIZE_RATIO

Method = Literal["simview", "crossia", "crossia_dann"]
FeatureCache = Literal["auto", "off", "augmented"]
Fraction = Annotated[float, Field(gt=0, le=1)]

LR_REFERENCE_BATCH = 32


class AugmentConfig(BaseModel):
    """The authors' train-time augmentation; no random crop, no flip."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    brightness: float = 0.4
    contrast: float = 0.4
    saturation: float = 0.2
    hue: float = 0.1
    jitter_p: float = Field(default=0.8, ge=0, le=1)
    grayscale_p: float = Field(default=0.2, ge=0, le=1)
    blur_sigma: tuple[float, float] = (0.1, 2.0)
    blur_p: float = Field(default=0.5, ge=0, le=1)


class DannConfig(BaseModel):
    """Gradient reversal weight lambda(p) = 2 / (1 + exp(-gamma p)) - 1, p = training progress."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    gamma: float = 10.0
    loss_weight: float = Field(
        default=0.1,
        ge=0,
        description="Weight of the domain loss in the total. 0.1 against 1.0, 5-shot "
        "CrossIA+DANN on the demo worlds: SR 0.944 vs 0.863 on seed 1 (the choice world), "
        "0.783 vs 0.545 on seed 0 (classical deblur); at 1.0 the domain term held SR below "
        "plain CrossIA's.",
    )


class TrainConfig(BaseModel):
    """Defaults fit two CPU cores at demo scale; `paper_profile` is the published setting."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    method: Method = "crossia"
    shots: int = Field(
        default=5, ge=0, description="photos per target used for training (recorded)"
    )
    backbone: BackboneName = "efficientnet_lite0"
    weights: Path | None = Field(
        default=None, description="None: wheel ImageNet weights (Lite0) / random init (ResNet)"
    )
    input_size: int = Field(
        default=192, ge=32, description="train-time square side; embeddings use eval_size"
    )
    epochs: int = Field(
        default=12,
        ge=1,
        description="chosen on the seed-1 demo world: 5-shot CrossIA SR 0.906 at 8 epochs, "
        "0.942 at 12 (about 50 s an epoch on 2 CPU cores)",
    )
    batch_size: int = Field(default=32, ge=2)
    lr: float = Field(default=0.1, gt=0, description=f"learning rate at batch {LR_REFERENCE_BATCH}")
    momentum: float = 0.9
    weight_decay: float = 1.5e-6
    seed: int = 0
    p_cross: float = Field(
        default=0.5,
        ge=0,
        le=1,
        description="chance an anchor whose instance has photos gets a photo",
    )
    photo_anchors: bool = Field(
        default=True,
        description="each training photo (at each scale) also anchors one cross pair per epoch "
        "with a random robot crop of its instance (False: robot crops are the only anchors, as "
        "in the authors' script)",
    )
    photo_scales: tuple[Fraction, ...] = Field(
        default=PHOTO_SCALES,
        min_length=1,
        description="each training photo is also used at its centre squares of these fractions "
        "of the short side, the views retrieval embeds photos at; (1.0,): whole photos only",
    )
    augment: AugmentConfig = AugmentConfig()
    dann: DannConfig = DannConfig()
    device: Literal["auto", "cpu", "cuda"] = "auto"
    threads: int | None = Field(
        default=None,
        ge=1,
        description="CPU intra-op threads for the run (None: leave torch's setting); on an "
        "oversubscribed machine 1 thread ran 7-10x faster than 2",
    )
    amp: Literal["auto", "on", "off"] = Field(default="auto", description="auto: on iff CUDA")
    feature_cache: FeatureCache = Field(
        default="auto",
        description="off: augment and run the frozen stages every step (the paper's loop); "
        "augmented: run them once on `augment_copies` seeded augmentations of each image and "
        "train on the cached maps, each view drawing one copy; auto: augmented on CPU, off on CUDA",
    )
    cache_precision: Literal["auto", "float32", "bfloat16"] = Field(
        default="auto",
        description="arithmetic of the frozen stages while the feature cache is built on CPU "
        "(with amp on it follows amp): auto = bfloat16 on a CPU with AMX tiles, where the "
        "frozen stages ran 2x faster, else float32; the trainable stage stays float32",
    )
    augment_copies: int = Field(
        default=3, ge=1, description="augmented copies per image in the feature cache"
    )

    @property
    def effective_lr(self) -> float:
        return self.lr * self.batch_size / LR_REFERENCE_BATCH

    def uses_feature_cache(self, device_type: str) -> bool:
        if self.feature_cache == "auto":
            return device_type != "cuda"
        return self.feature_cache == "augmented"

    @property
    def eval_size(self) -> int:
        """Centre-crop side for embedding: train squashes to 256 and eval crops 224 from 256."""
        return round(self.input_size / EVAL_RESIZE_RATIO)

    @classmethod
    def paper_profile(
        cls, weights: Path, method: Method = "crossia", shots: int = 5, seed: int = 0
    ) -> TrainConfig:
        """The authors' released setting: ResNet-50 from the SimSiam ImageNet checkpoint, 256 px
        squashed (224 eval), batch 32 at lr 0.1, 1000 epochs, mixed precision on CUDA, fresh
        augmentation through the whole network every step (no feature cache), robot crops the
        only pair anchors.

        The paper's text says batch 256 and lr 0.07 instead; at this project's linear scaling that
        is TrainConfig(..., batch_size=256, lr=0.07 * 32 / 256).
        """
        return cls(
            method=method,
            shots=shots,
            backbone="resnet50",
            weights=weights,
            input_size=256,
            epochs=1000,
            batch_size=32,
            lr=0.1,
            seed=seed,
            amp="auto",
            feature_cache="off",
            photo_scales=(1.0,),
            photo_anchors=False,
        )
