"""Fine-tuning: heads, pairing, losses, gradient reversal, frozen BatchNorm, determinism, and a
two-domain toy task that CrossIA must improve."""

from __future__ import annotations

import math
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from tasks.encoders import BackboneName, build_encoder, embed_images, load_trained_encoder
from tasks.torch_runtime import cpu_has_amx
from tasks.train import TrainConfig, TrainData, TrainResult, train_encoder
from tasks.train.augment import build_augment
from tasks.train.config import AugmentConfig
from tasks.train.dann import reversal_weight, reverse_grad
from tasks.train.loop import build_feature_cache
from tasks.train.losses import pair_loss
from tasks.train.pairs import Pairs, epoch_pairs

COLOURS = ((220, 40, 40), (40, 170, 60), (50, 80, 220))
N_TOY = 12  # 4 shapes x 3 colours


@pytest.fixture(autouse=True, scope="module")
def _one_thread() -> Iterator[None]:
    """The shared test machine oversubscribes its cores; two OpenMP threads then spin-wait."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def _draw(
    img: np.ndarray, kind: int, colour: tuple[int, int, int], cx: int, cy: int, r: int
) -> None:
    if kind == 0:
        cv2.circle(img, (cx, cy), r, colour, -1)
    elif kind == 1:
        cv2.rectangle(img, (cx - r, cy - r), (cx + r, cy + r), colour, -1)
    elif kind == 2:
        pts = np.array([[cx, cy - r], [cx - r, cy + r], [cx + r, cy + r]], np.int32)
        cv2.fillPoly(img, [pts], colour)
    else:
        cv2.rectangle(img, (cx - r, cy - r // 3), (cx + r, cy + r // 3), colour, -1)
        cv2.rectangle(img, (cx - r // 3, cy - r), (cx + r // 3, cy + r), colour, -1)


def toy_image(instance: int, robot: bool, rng: np.random.Generator, size: int = 64) -> np.ndarray:
    """A coloured shape; the "robot" domain is blurred, darker and noisy, the "photo" sharp."""
    img = np.empty((size, size, 3), np.uint8)
    img[:] = rng.integers(150, 240, 3)
    r = int(size * rng.uniform(0.25, 0.38))
    cx, cy = (size // 2 + int(rng.integers(-4, 5)) for _ in range(2))
    _draw(img, instance % 4, COLOURS[instance // 4], cx, cy, r)
    if not robot:
        return img
    x = cv2.GaussianBlur(img.astype(np.float32), (0, 0), 3.0) * rng.uniform(0.3, 0.5)
    x += rng.normal(0, 12, x.shape)
    out: np.ndarray = np.clip(x, 0, 255).astype(np.uint8)
    return out


#: The toy's photos frame their shape as tightly as its crops do (its gap is blur, darkness and
#: noise), and _mrr embeds them whole, so training uses them whole too.
TOY_PHOTO_SCALES = (1.0,)


def toy_data(crops_per: int, photos_per: int, seed: int = 0) -> TrainData:
    rng = np.random.default_rng(seed)
    ids = [i for i in range(N_TOY) for _ in range(crops_per)]
    photo_ids = [i for i in range(N_TOY) for _ in range(photos_per)]
    return TrainData(
        crops=[toy_image(i, True, rng) for i in ids],
        crop_instances=list(ids),
        photos=[toy_image(i, False, rng) for i in photo_ids],
        photo_instances=list(photo_ids),
    )


TINY = TrainConfig(method="crossia_dann", input_size=32, epochs=1, batch_size=4, seed=7)


@pytest.fixture(scope="module", params=["off", "augmented"])
def tiny_runs(request: pytest.FixtureRequest) -> tuple[TrainResult, TrainResult]:
    """Two runs with the same seed and data, per feature-cache mode."""
    data = toy_data(crops_per=1, photos_per=1)
    small = TrainData(
        data.crops[:6], data.crop_instances[:6], data.photos[:3], data.photo_instances[:3]
    )
    cfg = TINY.model_copy(update={"feature_cache": request.param})
    return train_encoder(small, cfg), train_encoder(small, cfg)


def test_reverse_grad_flips_and_scales_the_gradient() -> None:
    x = torch.tensor([1.0, -2.0, 3.0], requires_grad=True)
    y = reverse_grad(x, 0.3)
    assert torch.equal(y, x)
    (y * torch.tensor([1.0, 2.0, 3.0])).sum().backward()  # type: ignore[no-untyped-call]
    assert x.grad is not None
    torch.testing.assert_close(x.grad, torch.tensor([-0.3, -0.6, -0.9]))


def test_reversal_weight_ramp() -> None:
    assert reversal_weight(0.0) == 0.0
    assert reversal_weight(0.5) == pytest.approx(2 / (1 + math.exp(-5)) - 1)
    assert reversal_weight(0.5) == pytest.approx(0.98661, abs=1e-5)
    assert reversal_weight(1.0) == pytest.approx(0.99991, abs=1e-5)
    assert reversal_weight(0.1) == pytest.approx(0.46212, abs=1e-5)


def test_pair_loss_matches_a_hand_computation() -> None:
    p1 = torch.tensor([[1.0, 0.0]], requires_grad=True)
    p2 = torch.tensor([[1.0, 1.0]], requires_grad=True)
    z1 = torch.tensor([[2.0, 0.0]], requires_grad=True)
    z2 = torch.tensor([[0.0, 1.0]], requires_grad=True)
    logits1 = torch.tensor([[0.0, 0.0]], requires_grad=True)
    logits2 = torch.tensor([[math.log(3.0), 0.0]], requires_grad=True)
    loss = pair_loss(p1, p2, z1, z2, logits1, logits2, torch.tensor([0]))
    # D(p1, z2) = -cos 90 deg = 0; D(p2, z1) = -cos 45 deg; CE = ln 2 and ln(4/3).
    assert loss.sim.item() == pytest.approx(0.5 * (0.0 - 1 / math.sqrt(2)))
    assert loss.ce.item() == pytest.approx(0.5 * (math.log(2) + math.log(4 / 3)))
    assert loss.total.item() == pytest.approx(loss.sim.item() + loss.ce.item())
    loss.total.backward()  # type: ignore[no-untyped-call]
    assert z1.grad is None and z2.grad is None  # stop-gradient on z
    assert logits1.grad is not None and logits2.grad is not None  # both views classified


def test_pairing_policy() -> None:
    crop_labels = torch.tensor([0, 0, 0, 1, 1, 2])  # class 2 has a single crop
    photo_labels = torch.tensor([0, 0])  # only class 0 has photos (pool indices 6, 7)
    g = torch.Generator().manual_seed(0)
    always = epoch_pairs(crop_labels, photo_labels, 3, p_cross=1.0, generator=g)
    assert sorted(always.first.tolist()) == list(range(6))  # each crop anchors once
    for a, b, y in zip(
        always.first.tolist(), always.second.tolist(), always.labels.tolist(), strict=True
    ):
        assert y == int(crop_labels[a])
        if y == 0:
            assert b in (6, 7)
        elif y == 1:
            assert b != a and b in (3, 4)
        else:
            assert b == a
    never = epoch_pairs(crop_labels, photo_labels, 3, p_cross=0.0, generator=g)
    assert all(
        b < 6 and crop_labels[b] == crop_labels[a]
        for a, b in zip(never.first, never.second, strict=True)
    )
    mixed = [epoch_pairs(crop_labels, photo_labels, 3, 0.5, g) for _ in range(40)]
    partners_of_0 = [
        int(b) for p in mixed for a, b in zip(p.first, p.second, strict=True) if crop_labels[a] == 0
    ]
    assert any(b >= 6 for b in partners_of_0) and any(b < 6 for b in partners_of_0)


def test_photo_anchors_add_one_cross_pair_per_photo() -> None:
    crop_labels = torch.tensor([0, 0, 0, 1, 1, 2])
    photo_labels = torch.tensor([0, 0, 1])  # pool indices 6, 7 (class 0) and 8 (class 1)
    g = torch.Generator().manual_seed(0)
    pairs = epoch_pairs(crop_labels, photo_labels, 3, 0.0, g, photo_anchors=True)
    assert sorted(pairs.first.tolist()) == list(range(9))  # every crop and photo anchors once
    pool_labels = torch.cat([crop_labels, photo_labels])
    for a, b, y in zip(
        pairs.first.tolist(), pairs.second.tolist(), pairs.labels.tolist(), strict=True
    ):
        assert y == int(pool_labels[a]) == int(pool_labels[b])
        assert b < 6  # photos pair with robot crops; at p_cross 0 crops keep robot partners
    assert any(a >= 6 for a in pairs.first[:6].tolist())  # photo anchors are mixed in, not last
    without = epoch_pairs(crop_labels, photo_labels, 3, 0.0, g)
    assert len(without) == 6


def test_batches_spread_the_remainder_instead_of_trailing_a_small_batch() -> None:
    for n in range(1, 200):
        idx = torch.arange(n)
        batches = Pairs(idx, idx + 1000, idx % 7).batches(32)
        if n < 2:
            assert batches == []
            continue
        assert torch.equal(torch.cat([b.first for b in batches]), idx)  # every pair, in order
        assert torch.equal(torch.cat([b.second for b in batches]), idx + 1000)
        sizes = [len(b) for b in batches]
        assert max(sizes) - min(sizes) <= 1
        assert min(sizes) >= min(32, n) and max(sizes) < 64


def test_same_seed_gives_identical_weights(tiny_runs: tuple[TrainResult, TrainResult]) -> None:
    a, b = tiny_runs
    assert a.state_dict.keys() == b.state_dict.keys()
    assert all(torch.equal(a.state_dict[k], b.state_dict[k]) for k in a.state_dict)
    assert a.config.seed == 7 and [e.total for e in a.curve] == [e.total for e in b.curve]


def test_feature_cache_size_is_reported(tiny_runs: tuple[TrainResult, TrainResult]) -> None:
    result = tiny_runs[0]
    if result.config.feature_cache == "off":
        assert result.feature_cache_bytes == 0
    else:
        # 6 crops and 3 photos at each photo scale, x 3 copies of Lite0's block-10 output
        # (112 ch, 1/16 of 32 px), float16
        images = 6 + 3 * len(result.config.photo_scales)
        assert images == 15 and result.config.augment_copies == 3
        assert result.feature_cache_bytes == images * 3 * 112 * 2 * 2 * 2
        assert result.feature_cache_s > 0


def test_cache_precision_is_resolved_and_recorded() -> None:
    data = toy_data(crops_per=1, photos_per=1)
    small = TrainData(
        data.crops[:6], data.crop_instances[:6], data.photos[:3], data.photo_instances[:3]
    )
    runs = {
        p: train_encoder(
            small, TINY.model_copy(update={"feature_cache": "augmented", "cache_precision": p})
        )
        for p in ("float32", "bfloat16", "auto")
    }
    assert not runs["float32"].feature_cache_bf16 and runs["bfloat16"].feature_cache_bf16
    assert runs["auto"].feature_cache_bf16 == cpu_has_amx()
    f32, bf16 = runs["float32"].curve[0].total, runs["bfloat16"].curve[0].total
    assert f32 != bf16 and abs(f32 - bf16) < 0.05 * abs(f32)  # measured 0.2 to 1.7 %


def test_auto_feature_cache_is_on_for_cpu_only() -> None:
    assert TrainConfig().uses_feature_cache("cpu")
    assert not TrainConfig().uses_feature_cache("cuda")
    assert TrainConfig(feature_cache="augmented").uses_feature_cache("cuda")
    assert not TrainConfig(feature_cache="off").uses_feature_cache("cpu")
    assert TrainConfig.paper_profile(Path("simsiam.pth.tar")).feature_cache == "off"


@pytest.mark.parametrize("backbone", ["efficientnet_lite0", "resnet18"])
def test_frozen_split_composes_to_the_forward(backbone: BackboneName) -> None:
    encoder = build_encoder(backbone).eval()
    x = torch.rand(2, 3, 64, 64)
    with torch.no_grad():
        full, split = encoder(x), encoder.forward_from_frozen(encoder.frozen_forward(x))
    torch.testing.assert_close(split, full)


def test_feature_cache_holds_the_frozen_maps_of_seeded_augmentations() -> None:
    encoder = build_encoder("efficientnet_lite0")
    augment = build_augment(AugmentConfig())
    pool = torch.from_numpy(
        np.stack([toy_image(i, True, np.random.default_rng(i)) for i in range(5)])
    )
    pool = pool.permute(0, 3, 1, 2).contiguous()
    torch.manual_seed(3)
    cache = build_feature_cache(encoder, pool, augment, 2, torch.device("cpu"), batch_size=3)
    assert cache.shape == (10, 112, 4, 4) and cache.dtype == torch.float16
    assert encoder.training  # mode restored
    torch.manual_seed(3)
    x = pool.float() / 255
    views = [torch.cat([augment(x[:3]), augment(x[3:])]) for _ in range(2)]
    encoder.eval()
    with torch.no_grad():
        want = torch.cat([encoder(v) for v in views])
        got = encoder.forward_from_frozen(cache.float())
    torch.testing.assert_close(got, want, atol=2e-2, rtol=2e-2)
    assert not torch.equal(cache[:5], cache[5:])  # the copies are different augmentations


def test_only_the_last_stage_and_heads_change(tiny_runs: tuple[TrainResult, TrainResult]) -> None:
    result = tiny_runs[0]
    before = build_encoder("efficientnet_lite0")
    initial = before.state_dict()
    last_keys = {f"_blocks.{i}" for i in range(11, 16)} | {"_conv_head", "_bn1"}

    def in_last(key: str) -> bool:
        return any(key == p or key.startswith(p + ".") for p in last_keys)

    changed = {
        k for k, v in initial.items() if not torch.equal(v, result.state_dict[f"encoder.{k}"])
    }
    assert changed, "the last stage did not train"
    assert all(in_last(k) for k in changed), sorted(k for k in changed if not in_last(k))
    assert any(k.endswith("running_mean") for k in changed)  # last stage's BN is in train mode
    assert any(k.startswith("domain_head.") for k in result.state_dict)
    assert all(e.domain is not None and e.reversal_weight is not None for e in result.curve)


def test_trained_state_dict_loads_back(
    tiny_runs: tuple[TrainResult, TrainResult], tmp_path: Path
) -> None:
    result = tiny_runs[0]
    result.save(tmp_path / "model.pth")
    encoder = load_trained_encoder(tmp_path / "model.pth")
    assert not encoder.training
    assert all(
        torch.equal(v, result.state_dict[f"encoder.{k}"]) for k, v in encoder.state_dict().items()
    )


def test_paper_profile() -> None:
    cfg = TrainConfig.paper_profile(Path("simsiam.pth.tar"))
    assert (cfg.backbone, cfg.input_size, cfg.eval_size, cfg.epochs) == ("resnet50", 256, 224, 1000)
    assert not cfg.photo_anchors and TrainConfig().photo_anchors
    assert cfg.effective_lr == pytest.approx(0.1)
    assert TrainConfig(batch_size=64).effective_lr == pytest.approx(0.2)


def _mrr(encoder: torch.nn.Module, queries: TrainData, db: TrainData, size: int) -> float:
    q = embed_images(encoder, queries.photos, size=size)  # type: ignore[arg-type]
    c = embed_images(encoder, db.crops, size=size)  # type: ignore[arg-type]
    sims = q @ c.T
    crop_ids = np.array(db.crop_instances)
    scores = np.stack([sims[:, crop_ids == k].max(axis=1) for k in range(N_TOY)], axis=1)
    truth = np.array(queries.photo_instances)
    true_score = scores[np.arange(len(truth)), truth]
    ranks = (scores >= true_score[:, None]).sum(axis=1)  # ties count against the true instance
    return float((1.0 / ranks).mean())


@pytest.mark.slow
@pytest.mark.parametrize("feature_cache", ["off", "augmented"])
def test_crossia_bridges_a_toy_domain_gap(tmp_path: Path, feature_cache: str) -> None:
    data = toy_data(crops_per=8, photos_per=2, seed=0)
    queries = toy_data(crops_per=1, photos_per=3, seed=1)
    cfg = TrainConfig(
        method="crossia",
        input_size=64,
        # on an AVX-512 CPU 3 epochs took the uncached run's MRR only from 0.66 to 0.67-0.70;
        # 5 take it to 0.84
        epochs=5,
        batch_size=16,
        seed=0,
        feature_cache=feature_cache,  # type: ignore[arg-type]
        photo_scales=TOY_PHOTO_SCALES,
    )
    before = _mrr(build_encoder("efficientnet_lite0"), queries, data, cfg.eval_size)
    result = train_encoder(data, cfg)
    assert result.curve[-1].total < result.curve[0].total
    path = tmp_path / "toy.pth"
    result.save(path)
    after = _mrr(load_trained_encoder(path), queries, data, cfg.eval_size)
    assert after > before + 0.05, (before, after)


@pytest.mark.slow
def test_crossia_dann_stays_stable_and_bridges_a_toy_domain_gap(tmp_path: Path) -> None:
    """The adversarial branch must not blow up the features: a 2-class cross-entropy on
    bounded logits stays near log 2, and retrieval still improves.

    The feature cache is float32 on every CPU, so the run does not depend on AMX. At 5 epochs
    this toy's MRR went from 0.66 to 0.63-0.69 on a CPU without AMX (the 0.05 gain asked not
    reached); at 8 epochs it reaches 0.82."""
    data = toy_data(crops_per=8, photos_per=2, seed=0)
    queries = toy_data(crops_per=1, photos_per=3, seed=1)
    cfg = TrainConfig(method="crossia_dann", input_size=64, epochs=8, batch_size=16, seed=0,
                      feature_cache="augmented", cache_precision="float32",
                      photo_scales=TOY_PHOTO_SCALES)
    before = _mrr(build_encoder("efficientnet_lite0"), queries, data, cfg.eval_size)
    result = train_encoder(data, cfg)
    domains = [e.domain for e in result.curve]
    assert all(d is not None and d < 2.0 for d in domains), domains
    path = tmp_path / "toy-dann.pth"
    result.save(path)
    after = _mrr(load_trained_encoder(path), queries, data, cfg.eval_size)
    assert after > before + 0.05, (before, after)
