"""train_encoder: CrossIA / SimView / CrossIA+DANN fine-tuning of the last backbone stage."""

from __future__ import annotations

import math
import time
from collections.abc import Iterator
from contextlib import contextmanager

import torch
import torch.nn.functional as F
from tqdm import tqdm

from tasks.encoders import build_encoder
from tasks.encoders.checkpoints import CheckpointParts, read_state_dict, split_checkpoint
from tasks.encoders.preprocess import resize_batch
from tasks.torch_runtime import device as default_device
from tasks.torch_runtime import seed_everything, tune_malloc
from tasks.train.augment import build_augment
from tasks.train.config import TrainConfig
from tasks.train.dann import reversal_weight, reverse_grad
from tasks.train.data import TrainData
from tasks.train.losses import pair_loss
from tasks.train.model import FineTuneModel
from tasks.train.pairs import epoch_pairs
from tasks.train.result import EpochLosses, TrainResult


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


def train_encoder(data: TrainData, config: TrainConfig, progress: bool = False) -> TrainResult:
    start = time.perf_counter()
    tune_malloc()
    dev = _device(config)
    use_amp = config.amp == "on" or (config.amp == "auto" and dev.type == "cuda")
    seed_everything(config.seed)
    with _cpu_settings(dev.type == "cpu", config.threads):
        class_ids = data.class_ids()
        index = {c: i for i, c in enumerate(class_ids)}
        use_photos = config.method != "simview"
        photos = data.photos if use_photos else []
        crop_labels = torch.tensor([index[c] for c in data.crop_instances], dtype=torch.long)
        photo_labels = torch.tensor(
            [index[data.photo_instances[i]] for i in range(len(photos))], dtype=torch.long
        )
        pool = resize_batch(data.crops + photos, config.input_size, train=True)
        n_crops = len(data.crops)

        encoder = build_encoder(config.backbone, config.weights)
        model = FineTuneModel(
            encoder, len(class_ids), config.method == "crossia_dann", _pretrained_heads(config)
        ).to(dev)
        model.encoder.to(memory_format=torch.channels_last)  # type: ignore[call-overload]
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

        def views(idx: torch.Tensor) -> torch.Tensor:
            x = pool[idx].to(dev, non_blocking=True).float().div_(255)
            out: torch.Tensor = augment(x)
            return out.contiguous(memory_format=torch.channels_last)

        p_cross = config.p_cross if use_photos else 0.0
        epoch_batches = [
            epoch_pairs(crop_labels, photo_labels, len(class_ids), p_cross, generator).batches(
                config.batch_size
            )
            for _ in range(config.epochs)
        ]
        total_steps = sum(len(b) for b in epoch_batches)
        step, n_images, train_s = 0, 0, 0.0
        curve: list[EpochLosses] = []
        model.train()
        for epoch, batches in enumerate(epoch_batches):
            lr = config.effective_lr * 0.5 * (1.0 + math.cos(math.pi * epoch / config.epochs))
            for group in optimizer.param_groups:
                group["lr"] = lr
            sums = {"total": 0.0, "sim": 0.0, "ce": 0.0, "domain": 0.0}
            weight = None
            epoch_start = time.perf_counter()
            for batch in tqdm(batches, desc=f"epoch {epoch + 1}", disable=not progress):
                labels = batch.labels.to(dev)
                x1, x2 = views(batch.first), views(batch.second)
                with torch.autocast(dev.type, enabled=use_amp):
                    f1, f2 = model.encoder(x1), model.encoder(x2)
                    z1, z2 = model.projector(f1), model.projector(f2)
                    p1, p2 = model.predictor(z1), model.predictor(z2)
                    loss = pair_loss(
                        p1, p2, z1, z2, model.classifier(f1), model.classifier(f2), labels
                    )
                    total = loss.total
                    if model.domain_head is not None:
                        weight = reversal_weight(step / total_steps, config.dann.gamma)
                        feats = reverse_grad(torch.cat([f1, f2]), weight)
                        domains = torch.cat([batch.first, batch.second]).ge(n_crops).long()
                        domain = F.cross_entropy(model.domain_head(feats), domains.to(dev))
                        total = total + config.dann.loss_weight * domain
                        sums["domain"] += domain.item()
                optimizer.zero_grad(set_to_none=True)
                scaled: torch.Tensor = scaler.scale(total)
                scaled.backward()  # type: ignore[no-untyped-call]
                scaler.step(optimizer)
                scaler.update()
                sums["total"] += total.item()
                sums["sim"] += loss.sim.item()
                sums["ce"] += loss.ce.item()
                step += 1
                n_images += 2 * len(batch)
            train_s += time.perf_counter() - epoch_start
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
    )
