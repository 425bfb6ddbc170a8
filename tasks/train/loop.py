"""train_encoder: CrossIA / SimView / CrossIA+DANN fine-tuning of the last backbone stage.

Two ways to get the backbone features of a batch, sharing everything else (pairs, losses, DANN,
optimiser, schedule): "off" augments every view anew and runs the whole backbone (the paper's
loop); "augmented" runs the frozen stages once, before training, on `augment_copies` seeded
augmentations of every image, and each step runs only the last stage on cached maps.

In a process group of several ranks (see tasks.train.distributed) the step runs under
DistributedDataParallel: every rank draws the whole global batch's randomness, trains on its
slice (tasks.train.sharding), and the trainable BatchNorm layers normalise over the global
batch, so the run follows the single-process one up to float rounding.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass

import torch
import torch.distributed as dist
import torch.nn.functional as F
from torch import nn
from torch.nn.parallel import DistributedDataParallel
from tqdm import tqdm

from tasks.encoders import Encoder, build_encoder
from tasks.encoders.checkpoints import CheckpointParts, read_state_dict, split_checkpoint
from tasks.encoders.embed import photo_view
from tasks.encoders.preprocess import resize_batch
from tasks.torch_runtime import cpu_has_amx, seed_everything, tune_malloc
from tasks.torch_runtime import device as default_device
from tasks.train.augment import build_augment
from tasks.train.config import TrainConfig
from tasks.train.dann import reversal_weight, reverse_grad
from tasks.train.data import TrainData
from tasks.train.distributed import active_rank
from tasks.train.global_batchnorm import globalise_batchnorm
from tasks.train.losses import PairLoss, pair_loss
from tasks.train.model import FineTuneModel
from tasks.train.pairs import Pairs, epoch_pairs
from tasks.train.result import EpochLosses, TrainResult
from tasks.train.sharding import shard


@contextmanager
def _cpu_settings(deterministic: bool, threads: int | None) -> Iterator[None]:
    """Deterministic kernels and the thread count for one run, restored afterwards."""
    was_deterministic = torch.are_deterministic_algorithms_enabled()
    was_threads = torch.get_num_threads()
    torch.use_deterministic_algorithms(deterministic or was_deterministic)
    if threads is not None:
        torch.set_num_threads(threads)
    try:
        yield
    finally:
        torch.use_deterministic_algorithms(was_deterministic)
        torch.set_num_threads(was_threads)


def _device(config: TrainConfig) -> torch.device:
    return default_device() if config.device == "auto" else torch.device(config.device)


def _pretrained_heads(config: TrainConfig) -> CheckpointParts | None:
    if config.weights is None:
        return None
    return split_checkpoint(read_state_dict(config.weights), str(config.weights))


CACHE_BATCH = 128

# Pooled backbone features (f1, f2) of some rows of a batch's two views, with gradient through
# the last stage; the randomness is drawn for the whole batch, whichever rows are kept.
ViewFeatures = Callable[[Pairs, slice], tuple[torch.Tensor, torch.Tensor]]


@dataclass(frozen=True)
class StepLoss:
    total: torch.Tensor
    pair: PairLoss
    domain: torch.Tensor | None


def step_loss(
    model: FineTuneModel,
    f1: torch.Tensor,
    f2: torch.Tensor,
    batch: Pairs,
    n_crops: int,
    reversal: float,
    config: TrainConfig,
) -> StepLoss:
    """The CrossIA / SimView pair loss on backbone features, plus the DANN term when the model
    has a domain head: both views (robot crops and photos) train the discriminator behind a
    gradient reversal of weight `reversal`. Shared by the fresh and the cached-feature loops.

    The discriminator sees the L2-normalised feature (the one retrieval uses): on the raw
    feature the reversed gradient grows the feature's norm without bound, the logits with it,
    and training diverged (domain loss 26 -> 250, SR 0 on the demo world)."""
    z1, z2 = model.projector(f1), model.projector(f2)
    p1, p2 = model.predictor(z1), model.predictor(z2)
    labels = batch.labels.to(f1.device)
    pair = pair_loss(p1, p2, z1, z2, model.classifier(f1), model.classifier(f2), labels)
    if model.domain_head is None:
        return StepLoss(pair.total, pair, None)
    feats = reverse_grad(F.normalize(torch.cat([f1, f2]), dim=1), reversal)
    domains = torch.cat([batch.first, batch.second]).ge(n_crops).long().to(f1.device)
    domain = F.cross_entropy(model.domain_head(feats), domains)
    return StepLoss(pair.total + config.dann.loss_weight * domain, pair, domain)


def fresh_view_features(
    encoder: Encoder, pool: torch.Tensor, augment: torch.nn.Module, dev: torch.device
) -> ViewFeatures:
    """The paper's loop: augment both views anew and run the whole backbone every step."""

    def view(idx: torch.Tensor, rows: slice) -> torch.Tensor:
        x = pool[idx].to(dev, non_blocking=True).float().div_(255)
        out: torch.Tensor = augment(x)[rows]
        f: torch.Tensor = encoder(out.contiguous(memory_format=torch.channels_last))
        return f

    return lambda batch, rows: (view(batch.first, rows), view(batch.second, rows))


def build_feature_cache(
    encoder: Encoder,
    pool: torch.Tensor,
    augment: torch.nn.Module,
    copies: int,
    dev: torch.device,
    batch_size: int = CACHE_BATCH,
    progress: bool = False,
) -> torch.Tensor:
    """float16 (copies * N) x C x h x w frozen-stage maps, row k * N + i holding the k-th
    augmentation of pool image i; augmentation draws from the (seeded) torch RNG, copy by copy.

    The frozen stages are in eval mode whatever the encoder's mode, so these are exactly the
    maps the fresh loop would compute for the same augmented images."""
    n = len(pool)
    was_training = encoder.training
    encoder.eval()
    cache: torch.Tensor | None = None
    starts = [(k, s) for k in range(copies) for s in range(0, n, batch_size)]
    with torch.no_grad():
        for k, s in tqdm(starts, desc="feature cache", disable=not progress):
            x = pool[s : s + batch_size].to(dev, non_blocking=True).float().div_(255)
            x = augment(x).contiguous(memory_format=torch.channels_last)
            h = encoder.frozen_forward(x).half()
            if cache is None:
                cache = torch.empty(
                    (copies * n, *h.shape[1:]), dtype=torch.float16, device=dev
                ).contiguous(memory_format=torch.channels_last)
            cache[k * n + s : k * n + s + len(h)] = h
    encoder.train(was_training)
    assert cache is not None
    return cache


def cached_view_features(
    encoder: Encoder, cache: torch.Tensor, copies: int, generator: torch.Generator
) -> ViewFeatures:
    """Each view picks one of its image's cached augmentations at random (seeded); a pair of an
    image with itself (an instance with one crop) gets two different copies when copies > 1."""
    n = len(cache) // copies

    def view(idx: torch.Tensor, copy: torch.Tensor) -> torch.Tensor:
        h = cache[(copy * n + idx).to(cache.device)].float()
        f: torch.Tensor = encoder.forward_from_frozen(
            h.contiguous(memory_format=torch.channels_last)
        )
        return f

    def features(batch: Pairs, rows: slice) -> tuple[torch.Tensor, torch.Tensor]:
        size = (len(batch),)
        c1 = torch.randint(copies, size, generator=generator)
        c2 = torch.randint(copies, size, generator=generator)
        if copies > 1:
            shift = torch.randint(1, copies, size, generator=generator)
            c2 = torch.where(batch.first == batch.second, (c1 + shift) % copies, c2)
        return view(batch.first[rows], c1[rows]), view(batch.second[rows], c2[rows])

    return features


class TrainStep(nn.Module):
    """A step's features and loss as one forward, so DistributedDataParallel sees the whole
    computation that touches the trainable parameters."""

    def __init__(
        self, model: FineTuneModel, features: ViewFeatures, n_crops: int, config: TrainConfig
    ) -> None:
        super().__init__()
        self.model = model
        self.features = features
        self.n_crops = n_crops
        self.config = config

    def forward(self, batch: Pairs, rows: slice, reversal: float) -> StepLoss:
        f1, f2 = self.features(batch, rows)
        local = Pairs(batch.first[rows], batch.second[rows], batch.labels[rows])
        return step_loss(self.model, f1, f2, local, self.n_crops, reversal, self.config)


def _global_sums(sums: dict[str, float], dev: torch.device) -> dict[str, float]:
    total = torch.tensor(list(sums.values()), dtype=torch.float64, device=dev)
    dist.all_reduce(total)
    return dict(zip(sums, total.tolist(), strict=True))


def train_encoder(data: TrainData, config: TrainConfig, progress: bool = False) -> TrainResult:
    start = time.perf_counter()
    tune_malloc()
    rank = active_rank()
    dev = _device(config)
    use_amp = config.amp == "on" or (config.amp == "auto" and dev.type == "cuda")
    use_cache = config.uses_feature_cache(dev.type)
    # CPU autocast computes in bfloat16; amp on CPU casts the cache the same way
    cache_bf16 = dev.type == "cpu" and (
        use_amp
        or config.cache_precision == "bfloat16"
        or (config.cache_precision == "auto" and cpu_has_amx())
    )
    seed_everything(config.seed)
    with _cpu_settings(dev.type == "cpu", config.threads):
        class_ids = data.class_ids()
        index = {c: i for i, c in enumerate(class_ids)}
        use_photos = config.method != "simview"
        # Each photo at every scale that retrieval embeds photos at (embed_photos).
        views = (
            [
                (photo_view(p, f), i)
                for p, i in zip(data.photos, data.photo_instances, strict=True)
                for f in config.photo_scales
            ]
            if use_photos
            else []
        )
        photos = [p for p, _ in views]
        crop_labels = torch.tensor([index[c] for c in data.crop_instances], dtype=torch.long)
        photo_labels = torch.tensor([index[i] for _, i in views], dtype=torch.long)
        pool = resize_batch(data.crops + photos, config.input_size, train=True)
        n_crops = len(data.crops)

        encoder = build_encoder(config.backbone, config.weights)
        model = FineTuneModel(
            encoder, len(class_ids), config.method == "crossia_dann", _pretrained_heads(config)
        ).to(dev)
        model.encoder.to(memory_format=torch.channels_last)  # type: ignore[call-overload]
        global_bns = (
            []
            if rank is None
            else globalise_batchnorm(
                model, [model.encoder.last_stage(), model.projector, model.predictor]
            )
        )
        params = model.trainable_parameters()
        optimizer = torch.optim.SGD(
            params,
            lr=config.effective_lr,
            momentum=config.momentum,
            weight_decay=config.weight_decay,
        )
        scaler = torch.amp.GradScaler(dev.type, enabled=use_amp)
        augment = build_augment(config.augment).to(dev)
        generator = torch.Generator().manual_seed(config.seed)

        p_cross = config.p_cross if use_photos else 0.0
        epoch_batches = [
            epoch_pairs(
                crop_labels,
                photo_labels,
                len(class_ids),
                p_cross,
                generator,
                photo_anchors=config.photo_anchors,
            ).batches(config.batch_size)
            for _ in range(config.epochs)
        ]
        cache_bytes, cache_s = 0, 0.0
        if use_cache:
            cache_start = time.perf_counter()
            with torch.autocast(dev.type, enabled=use_amp or cache_bf16):
                cache = build_feature_cache(
                    model.encoder, pool, augment, config.augment_copies, dev, progress=progress
                )
            cache_bytes = cache.numel() * cache.element_size()
            cache_s = time.perf_counter() - cache_start
            del pool
            copy_generator = torch.Generator().manual_seed(config.seed + 1)
            features = cached_view_features(
                model.encoder, cache, config.augment_copies, copy_generator
            )
        else:
            features = fresh_view_features(model.encoder, pool, augment, dev)
        total_steps = sum(len(b) for b in epoch_batches)
        step, n_images, train_s = 0, 0, 0.0
        curve: list[EpochLosses] = []
        train_step = TrainStep(model, features, n_crops, config)
        run_step: nn.Module = (
            train_step
            if rank is None
            # Global BatchNorm statistics keep the ranks' buffers identical: no per-step broadcast.
            else DistributedDataParallel(train_step, forward_sync_buffers=False)
        )
        rank_index, world_size = (rank.rank, rank.world_size) if rank else (0, 1)
        model.train()
        for epoch, batches in enumerate(epoch_batches):
            lr = config.effective_lr * 0.5 * (1.0 + math.cos(math.pi * epoch / config.epochs))
            for group in optimizer.param_groups:
                group["lr"] = lr
            sums = {"total": 0.0, "sim": 0.0, "ce": 0.0, "domain": 0.0}
            weight = None
            epoch_start = time.perf_counter()
            for batch in tqdm(batches, desc=f"epoch {epoch + 1}", disable=not progress):
                if model.domain_head is not None:
                    weight = reversal_weight(step / total_steps, config.dann.gamma)
                part = shard(len(batch), rank_index, world_size)
                for bn in global_bns:
                    bn.synced = part.synced
                with torch.autocast(dev.type, enabled=use_amp):
                    loss: StepLoss = run_step(batch, part.rows, weight or 0.0)
                optimizer.zero_grad(set_to_none=True)
                objective = loss.total if part.loss_weight == 1.0 else loss.total * part.loss_weight
                scaled: torch.Tensor = scaler.scale(objective)
                scaled.backward()  # type: ignore[no-untyped-call]
                scaler.step(optimizer)
                scaler.update()
                sums["total"] += part.share * loss.total.item()
                sums["sim"] += part.share * loss.pair.sim.item()
                sums["ce"] += part.share * loss.pair.ce.item()
                if loss.domain is not None:
                    sums["domain"] += part.share * loss.domain.item()
                step += 1
                n_images += 2 * len(batch)
            train_s += time.perf_counter() - epoch_start
            if rank is not None:
                sums = _global_sums(sums, dev)
            n = max(len(batches), 1)
            curve.append(
                EpochLosses(
                    epoch=epoch,
                    lr=lr,
                    total=sums["total"] / n,
                    sim=sums["sim"] / n,
                    ce=sums["ce"] / n,
                    domain=sums["domain"] / n if model.domain_head is not None else None,
                    reversal_weight=weight,
                )
            )
        model.eval()
        state = {k: v.detach().cpu().clone() for k, v in model.state_dict().items()}
    return TrainResult(
        state_dict=state,
        curve=curve,
        wall_s=time.perf_counter() - start,
        config=config,
        n_params_trained=sum(p.numel() for p in params),
        class_ids=class_ids,
        eval_size=config.eval_size,
        images_per_s=n_images / train_s if train_s > 0 else 0.0,
        device=str(dev),
        amp=use_amp,
        feature_cache_bytes=cache_bytes,
        feature_cache_s=cache_s,
        feature_cache_bf16=use_cache and cache_bf16,
    )
