"""Deblur stage: blur score, classical and learned deblurring, training determinism."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from tasks.deblur import (
    DeblurConfig,
    LearnedConfig,
    blur_score,
    deblur_batch,
    make_deblurrer,
    select_sharpest,
    synthesize_pairs,
    train_deblur_net,
)
from tasks.deblur.metrics import psnr
from tasks.deblur.network import DeblurNet
from tasks.deblur.synthesis import motion_kernel


def scene(seed: int, height: int = 120, width: int = 160) -> np.ndarray:
    """Flat-shaded rectangles and discs on a smooth background, like an indoor frame."""
    rng = np.random.default_rng(seed)
    image = np.full((height, width, 3), 128, np.uint8)
    for _ in range(25):
        colour = tuple(int(c) for c in rng.integers(0, 256, 3))
        x, y = (int(v) for v in rng.integers(0, (width, height)))
        size = int(rng.integers(6, 30))
        if rng.random() < 0.5:
            cv2.rectangle(image, (x, y), (x + size, y + size // 2), colour, -1)
        else:
            cv2.circle(image, (x, y), size // 2, colour, -1, lineType=cv2.LINE_AA)
    return image


def motion_blur(image: np.ndarray, length: float, angle_deg: float) -> np.ndarray:
    kernel = motion_kernel(length, np.deg2rad(angle_deg))
    blurred = cv2.filter2D(image.astype(np.float32), -1, kernel, borderType=cv2.BORDER_REFLECT)
    return np.clip(np.rint(blurred), 0, 255).astype(np.uint8)


def tiny_state() -> dict[str, torch.Tensor]:
    torch.manual_seed(0)
    net = DeblurNet(width=8, blocks=2)
    for parameter in net.parameters():
        torch.nn.init.normal_(parameter, std=0.05)
    return net.state_dict()


def test_motion_kernel_is_normalised_and_centred() -> None:
    kernel = motion_kernel(9.0, np.deg2rad(30.0))
    ys, xs = np.mgrid[: kernel.shape[0], : kernel.shape[1]]
    centre = (kernel.shape[0] - 1) / 2
    assert kernel.sum() == pytest.approx(1.0, abs=1e-5)
    assert (kernel * ys).sum() == pytest.approx(centre, abs=0.05)
    assert (kernel * xs).sum() == pytest.approx(centre, abs=0.05)


def test_blur_score_ranks_blurred_below_sharp() -> None:
    sharp = scene(1)
    scores = [blur_score(motion_blur(sharp, length, 20.0)) for length in (3, 7, 15)]
    assert blur_score(sharp) > scores[0] > scores[1] > scores[2]
    assert select_sharpest([scores[2], blur_score(sharp), scores[0]], 2) == [1, 2]


def test_none_is_identity() -> None:
    image = scene(2)
    out = make_deblurrer(DeblurConfig())(image)
    assert out is not image
    np.testing.assert_array_equal(out, image)


def test_classical_raises_psnr_of_motion_blurred_image() -> None:
    deblurrer = make_deblurrer(DeblurConfig(method="classical"))
    gains = []
    for seed in range(3):
        sharp = scene(seed)
        blurred = motion_blur(sharp, 7.0, 35.0 * seed)
        gains.append(psnr(deblurrer(blurred), sharp) - psnr(blurred, sharp))
    assert min(gains) > 0.1


def test_classical_leaves_sharp_frames_alone() -> None:
    cells = np.random.default_rng(3).integers(0, 2, (60, 80, 1), np.uint8) * 255
    sharp = np.kron(cells, np.ones((2, 2, 3), np.uint8))
    np.testing.assert_array_equal(make_deblurrer(DeblurConfig(method="classical"))(sharp), sharp)


@pytest.mark.parametrize("method", ["none", "classical", "learned"])
def test_shapes_and_dtypes_preserved(method: str) -> None:
    config = DeblurConfig.model_validate({"method": method, "learned": {"batch_size": 2}})
    deblurrer = make_deblurrer(config, tiny_state() if method == "learned" else None)
    frames = [scene(4, 67, 101), scene(5, 67, 101), scene(6, 48, 64)]
    outputs = deblur_batch(frames, deblurrer)
    assert [o.shape for o in outputs] == [f.shape for f in frames]
    assert all(o.dtype == np.uint8 for o in outputs)
    single = deblurrer(frames[2])
    np.testing.assert_array_equal(single, outputs[2])


def test_tiled_inference_matches_whole_frame() -> None:
    state = tiny_state()
    image = scene(7, 150, 210)
    whole = make_deblurrer(DeblurConfig(method="learned"), state)(image)
    config = DeblurConfig(method="learned", learned=LearnedConfig(tile=96, tile_overlap=32))
    tiled = make_deblurrer(config, state)(image)
    assert np.abs(whole.astype(int) - tiled.astype(int)).max() <= 1


def test_synthesize_pairs_is_seeded() -> None:
    frames = [scene(8), scene(9)]
    blurred, sharp = synthesize_pairs(frames, 6, 32, seed=3)
    again, _ = synthesize_pairs(frames, 6, 32, seed=3)
    assert blurred.shape == sharp.shape == (6, 32, 32, 3)
    assert blurred.dtype == sharp.dtype == np.uint8
    np.testing.assert_array_equal(blurred, again)
    assert not np.array_equal(blurred, synthesize_pairs(frames, 6, 32, seed=4)[0])
    assert np.mean([blur_score(b) for b in blurred]) < np.mean([blur_score(s) for s in sharp])


def test_training_is_deterministic_and_weights_round_trip(tmp_path: Path) -> None:
    frames = [scene(seed) for seed in range(5)]
    options = {
        "epochs": 2,
        "pairs": 32,
        "patch": 32,
        "batch_size": 8,
        "width": 8,
        "blocks": 1,
        "eval_pairs": 4,
        "device": "cpu",
    }
    first = train_deblur_net(frames, seed=5, **options)  # type: ignore[arg-type]
    second = train_deblur_net(frames, seed=5, **options)  # type: ignore[arg-type]
    assert len(first.curve) == 2
    assert first.state_dict.keys() == second.state_dict.keys()
    for key, value in first.state_dict.items():
        assert torch.equal(value, second.state_dict[key]), key
    assert any(not torch.equal(v, torch.zeros_like(v)) for v in first.state_dict.values())

    path = tmp_path / "deblur.pt"
    torch.save(first.state_dict, path)
    config = DeblurConfig(method="learned", learned=LearnedConfig(weights_path=path))
    image = scene(11)
    from_file = make_deblurrer(config)(image)
    np.testing.assert_array_equal(from_file, make_deblurrer(config, None)(image))
    np.testing.assert_array_equal(
        from_file, make_deblurrer(DeblurConfig(method="learned"), first.state_dict)(image)
    )


def test_exported_program_adapter(tmp_path: Path) -> None:
    net = DeblurNet.from_state_dict(tiny_state()).eval()
    example = torch.rand(2, 3, 64, 96)
    dynamic = {0: torch.export.Dim.AUTO, 2: torch.export.Dim.AUTO, 3: torch.export.Dim.AUTO}
    path = tmp_path / "deblur.pt2"
    torch.export.save(torch.export.export(net, (example,), dynamic_shapes=(dynamic,)), path)
    config = DeblurConfig(method="learned", learned=LearnedConfig(exported_path=path))
    image = scene(12, 80, 128)
    expected = make_deblurrer(DeblurConfig(method="learned"), net.state_dict())(image)
    np.testing.assert_array_equal(make_deblurrer(config)(image), expected)


def test_learned_without_weights_is_rejected() -> None:
    with pytest.raises(ValueError, match="learned_state"):
        make_deblurrer(DeblurConfig(method="learned"))


def test_short_training_improves_psnr_on_synthetic_blur() -> None:
    """A few seconds of training must raise PSNR on held-out synthetic motion blur. A net stuck at
    its identity init gains 0 dB; with these settings the former L1 loss gained about 0.06 dB and
    the MSE loss about 0.18 dB."""
    frames = [scene(seed) for seed in range(20, 30)]
    result = train_deblur_net(
        frames,
        seed=0,
        epochs=3,
        pairs=384,
        patch=32,
        batch_size=16,
        width=16,
        blocks=2,
        eval_pairs=64,
        device="cpu",
    )
    assert result.config["loss"] == "mse"
    assert result.psnr_after > result.psnr_before + 0.12, (result.psnr_before, result.psnr_after)
