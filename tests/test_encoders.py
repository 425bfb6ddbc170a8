"""Encoders: weight loading (wheel, torchvision, SimSiam formats), numerics, embeddings."""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
import torch
from torch import nn

from tasks.encoders import CheckpointError, build_encoder, embed_images, embed_photos, preprocess
from tasks.encoders.build import lite0_weights_path
from tasks.encoders.checkpoints import load_strict, read_state_dict, split_checkpoint
from tasks.encoders.efficientnet_lite import EfficientNetLite0
from tasks.encoders.embed import PHOTO_CHUNK, centre_square
from tasks.encoders.framing import CLOSE_UP_MARGIN, frame_photos
from tasks.encoders.resnet import ResNet
from tasks.frame_codec import DecodedImages, encode_rgb_png
from tasks.train import heads


@pytest.fixture(autouse=True, scope="module")
def _one_thread() -> Iterator[None]:
    """The shared test machine oversubscribes its cores; two OpenMP threads then spin-wait."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def _random_images(n: int, seed: int = 0) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    return [
        rng.integers(0, 256, (int(rng.integers(20, 90)), int(rng.integers(20, 90)), 3), np.uint8)
        for _ in range(n)
    ]


def test_lite0_wheel_weights_load_strictly_all_296_tensors() -> None:
    sd = read_state_dict(lite0_weights_path())
    parts = split_checkpoint(sd)
    assert parts.imagenet_head is not None
    assert len(sd) == 296
    assert len(parts.backbone) + len(parts.imagenet_head) == 296
    load_strict(EfficientNetLite0(), parts.backbone, "wheel")
    nn.Linear(1280, 1000).load_state_dict(parts.imagenet_head, strict=True)


def test_lite0_classifies_a_real_photo() -> None:
    cbook = pytest.importorskip("matplotlib.cbook")
    from PIL import Image

    with cbook.get_sample_data("grace_hopper.jpg") as f:
        photo = np.asarray(Image.open(f).convert("RGB"))
    parts = split_checkpoint(read_state_dict(lite0_weights_path()))
    assert parts.imagenet_head is not None
    fc = nn.Linear(1280, 1000)
    fc.load_state_dict(parts.imagenet_head)
    encoder = build_encoder("efficientnet_lite0").eval()
    with torch.no_grad():
        logits = fc(encoder(preprocess([photo], 224, train=True)))
    assert int(logits.argmax()) in (652, 834)  # military uniform, suit


def test_embeddings_are_finite_and_unit_norm() -> None:
    encoder = build_encoder("efficientnet_lite0")
    emb = embed_images(encoder, _random_images(5), size=64, batch_size=2)
    assert emb.shape == (5, 1280) and emb.dtype == np.float32
    assert np.isfinite(emb).all()
    np.testing.assert_allclose(np.linalg.norm(emb, axis=1), 1.0, atol=1e-5)


def test_centre_square_takes_the_middle_of_the_short_side() -> None:
    image = np.arange(6 * 10 * 3, dtype=np.uint8).reshape(6, 10, 3)
    half = centre_square(image, 0.5)
    assert half.shape == (3, 3, 3)
    np.testing.assert_array_equal(half, image[1:4, 3:6])
    assert centre_square(image, 1.0).shape == (6, 6, 3)


def _object_in_clutter() -> tuple[np.ndarray, np.ndarray]:
    """A 96 px object (checks and a disc) and a 640 x 480 photo holding it in its middle with
    clutter around it."""
    yy, xx = np.mgrid[0:96, 0:96]
    obj = np.where(((yy // 16 + xx // 16) % 2 == 0)[..., None], [220, 30, 30], [240, 220, 40])
    obj[(yy - 48) ** 2 + (xx - 48) ** 2 < 20**2] = [30, 160, 60]
    obj = obj.astype(np.uint8)
    coarse = np.random.default_rng(3).integers(60, 200, (12, 16, 3), dtype=np.uint8)
    photo = cv2.resize(coarse, (640, 480), interpolation=cv2.INTER_CUBIC)
    photo[192:288, 272:368] = obj
    return obj, photo


def test_photo_embedding_is_closer_to_a_tight_crop_of_its_centred_object() -> None:
    """A photo holding an object in its middle with clutter around it, as a phone takes it,
    against a tight crop of the object, as the robot cuts it."""
    obj, photo = _object_in_clutter()
    encoder = build_encoder("efficientnet_lite0")
    crop = embed_images(encoder, [obj], size=96)[0]
    whole = embed_images(encoder, [photo], size=96)[0]
    multi = embed_photos(encoder, [photo], size=96)
    np.testing.assert_allclose(np.linalg.norm(multi, axis=1), 1.0, atol=1e-5)
    assert float(multi[0] @ crop) > float(whole @ crop) + 0.01
    single = embed_photos(encoder, [photo], size=96, scales=(1.0,))
    np.testing.assert_allclose(single[0], whole, atol=1e-6)


def test_a_photo_the_object_fills_is_judged_a_close_up_and_embedded_whole() -> None:
    """Against the crops it is matched with, a close-up (here the crop's own image) is judged
    so and keeps its whole-frame embedding; a photo with room around its object keeps the
    centre squares'. Another encoder embeds the views the reference encoder chose."""
    obj, photo = _object_in_clutter()
    encoder = build_encoder("efficientnet_lite0")
    noise = np.random.default_rng(5).integers(0, 255, (2, 96, 96, 3), dtype=np.uint8)
    crops = embed_images(encoder, [obj, *noise], size=96)
    centre_only = embed_photos(encoder, [obj, photo], size=96)
    framed = frame_photos([obj, photo], crops, encoder, size=96)
    assert framed.close_up.tolist() == [True, False]
    assert framed.whole_score[0] == pytest.approx(1.0, abs=1e-5)
    assert framed.whole_score[0] > framed.centre_score[0] + CLOSE_UP_MARGIN
    np.testing.assert_allclose(framed.vectors[0], crops[0], atol=1e-5)
    np.testing.assert_allclose(framed.vectors[1], centre_only[1], atol=1e-6)
    assert float(centre_only[0] @ crops[0]) < 0.99
    # with a margin no close-up can clear, every photo keeps its centre squares
    kept = frame_photos([obj, photo], crops, encoder, size=96, margin=2.0)
    assert not kept.close_up.any()
    np.testing.assert_allclose(kept.vectors, centre_only, atol=1e-6)

    torch.manual_seed(0)
    other = build_encoder("resnet18")
    chosen = embed_photos(other, [obj, photo], size=96, close_up=framed.close_up)
    np.testing.assert_allclose(chosen[0], embed_images(other, [obj], size=96)[0], atol=1e-5)
    np.testing.assert_allclose(chosen[1], embed_photos(other, [photo], size=96)[0], atol=1e-5)
    with pytest.raises(ValueError, match="marks 1 photos, not 2"):
        embed_photos(other, [obj, photo], size=96, close_up=np.array([True]))


class _CountedBlobs(Sequence[bytes]):
    """Encoded images that record which rows each read asked for."""

    def __init__(self, blobs: list[bytes]) -> None:
        self.blobs = blobs
        self.reads: list[range] = []

    def __len__(self) -> int:
        return len(self.blobs)

    def __getitem__(self, index: int | slice) -> Any:
        rows = range(len(self.blobs))[index]
        self.reads.append(rows if isinstance(rows, range) else range(rows, rows + 1))
        return self.blobs[index]


def test_encoded_photos_are_decoded_once_a_chunk_at_a_time_and_embed_as_decoded_ones() -> None:
    photos = _random_images(PHOTO_CHUNK + 9, seed=3)
    blobs = _CountedBlobs([encode_rgb_png(p) for p in photos])  # lossless: the same pixels
    close_up = np.zeros(len(photos), dtype=bool)
    close_up[[2, PHOTO_CHUNK + 4]] = True
    encoder = build_encoder("efficientnet_lite0")
    lazy = embed_photos(encoder, DecodedImages(blobs), size=64, close_up=close_up)
    np.testing.assert_allclose(lazy, embed_photos(encoder, photos, size=64, close_up=close_up),
                               atol=1e-6)
    assert max(len(r) for r in blobs.reads) <= PHOTO_CHUNK
    assert sorted(i for r in blobs.reads for i in r) == list(range(len(photos)))
    np.testing.assert_allclose(lazy[PHOTO_CHUNK + 4],
                               embed_images(encoder, [photos[PHOTO_CHUNK + 4]], size=64)[0],
                               atol=1e-6)

    blobs.reads.clear()
    crops = embed_images(encoder, photos[:5], size=64)
    framed = frame_photos(DecodedImages(blobs), crops, encoder, size=64)
    assert sorted(i for r in blobs.reads for i in r) == list(range(len(photos)))
    decoded = frame_photos(photos, crops, encoder, size=64)
    np.testing.assert_allclose(framed.vectors, decoded.vectors, atol=1e-6)
    assert DecodedImages(blobs)[-1].shape == photos[-1].shape


def test_preprocess_geometry_and_range() -> None:
    wide = np.full((50, 100, 3), 255, np.uint8)
    wide[:, :20] = 0
    eval_x = preprocess([wide], 32, train=False)
    train_x = preprocess([wide], 32, train=True)
    assert eval_x.shape == train_x.shape == (1, 3, 32, 32)
    assert eval_x.min() == 1.0  # the centre crop drops the black left band
    assert train_x.min() == 0.0  # squashing keeps it
    with pytest.raises(ValueError, match="uint8"):
        preprocess([wide.astype(np.float32)], 32, train=False)


def test_frozen_stages_stay_in_eval_mode_and_frozen() -> None:
    for encoder in (build_encoder("efficientnet_lite0"), build_encoder("resnet18")):
        encoder.train()
        frozen = [m for s in encoder.frozen_stages() for m in s.modules()]
        assert frozen and not any(m.training for m in frozen)
        assert all(m.training for m in encoder.last_stage().modules())
        assert not any(p.requires_grad for s in encoder.frozen_stages() for p in s.parameters())
        assert all(p.requires_grad for p in encoder.last_stage().parameters())


def test_resnet18_from_torchvision_format(tmp_path: Path) -> None:
    source = ResNet("resnet18")
    sd = dict(source.state_dict())
    sd |= {"fc.weight": torch.randn(1000, 512), "fc.bias": torch.randn(1000)}
    torch.save(sd, tmp_path / "tv.pth")
    encoder = build_encoder("resnet18", tmp_path / "tv.pth")
    for k, v in encoder.state_dict().items():
        assert torch.equal(v, sd[k]), k
    assert encoder.feature_dim == 512
    assert encoder(torch.rand(2, 3, 64, 64)).shape == (2, 512)


def test_simsiam_format_splits_into_backbone_projector_predictor(tmp_path: Path) -> None:
    backbone = ResNet("resnet18").state_dict()
    proj, pred = heads.projector(512).state_dict(), heads.predictor().state_dict()
    sd = {f"module.encoder.{k}": v for k, v in backbone.items()}
    sd |= {f"module.encoder.fc.{k}": v for k, v in proj.items()}
    sd |= {f"module.predictor.{k}": v for k, v in pred.items()}
    torch.save({"epoch": 100, "arch": "resnet18", "state_dict": sd}, tmp_path / "simsiam.pth.tar")

    encoder = build_encoder("resnet18", tmp_path / "simsiam.pth.tar")
    assert all(torch.equal(v, backbone[k]) for k, v in encoder.state_dict().items())
    parts = split_checkpoint(read_state_dict(tmp_path / "simsiam.pth.tar"))
    assert parts.projector is not None and parts.predictor is not None
    load_strict(heads.projector(512), parts.projector, "projector")
    load_strict(heads.predictor(), parts.predictor, "predictor")


def test_mismatching_checkpoint_names_the_keys(tmp_path: Path) -> None:
    sd = dict(ResNet("resnet18").state_dict())
    del sd["layer2.0.conv1.weight"]
    sd["layer5.0.conv1.weight"] = torch.zeros(1)
    torch.save(sd, tmp_path / "bad.pth")
    with pytest.raises(CheckpointError) as err:
        build_encoder("resnet18", tmp_path / "bad.pth")
    assert "layer2.0.conv1.weight" in str(err.value)
    assert "layer5.0.conv1.weight" in str(err.value)
    with pytest.raises(CheckpointError, match="shape mismatches"):
        build_encoder("resnet50", tmp_path / "bad.pth")
