"""What makes a robot camera image different from a rendered one, one function per effect."""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

F32 = NDArray[np.float32]
U8 = NDArray[np.uint8]
U16 = NDArray[np.uint16]

DEPTH_MIN_M = 0.4
DEPTH_MAX_M = 4.5


def exposure_sequence(n: int, rng: np.random.Generator) -> tuple[F32, F32]:
    """Per-frame gain and white-balance multipliers that drift slowly, like a lagging auto
    exposure: gain about 0.7-1.4, channel gains within about +-10%."""
    gain = np.empty(n, np.float32)
    wb = np.empty((n, 3), np.float32)
    g, w = 0.0, np.zeros(3)
    for i in range(n):
        g = 0.9 * g + rng.normal(0, 0.08)
        w = 0.95 * w + rng.normal(0, 0.02, 3)
        gain[i] = np.exp(g)
        wb[i] = np.exp(w - w.mean())
    return gain, wb


def apply_exposure(rgb: F32, gain: float, wb: F32) -> F32:
    return rgb * (gain * wb)[None, None, :].astype(np.float32)


def add_sensor_noise(
    rgb: F32, rng: np.random.Generator, shot: float = 0.002, read: float = 0.008
) -> F32:
    """Signal-dependent (shot) plus constant (read) Gaussian noise, per channel."""
    sigma = np.sqrt(shot * np.clip(rgb, 0, None) + read**2).astype(np.float32)
    noise = rng.standard_normal(rgb.shape, dtype=np.float32) * sigma
    return np.asarray(rgb + noise, dtype=np.float32)


def to_uint8(rgb: F32) -> U8:
    """Clip to the sensor's range with a mild tone curve (a little gamma lift)."""
    x = np.clip(rgb, 0.0, 1.0) ** np.float32(0.9)
    return np.asarray(np.rint(x * 255), dtype=np.uint8)


def encode_jpeg(rgb: U8, quality: int) -> bytes:
    ok, buf = cv2.imencode(
        ".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, quality]
    )
    if not ok:
        raise RuntimeError("JPEG encoding failed")
    return bytes(buf.tobytes())


def decode_jpeg(data: bytes) -> U8:
    img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    if img is None:
        raise ValueError("not a JPEG image")
    return np.asarray(cv2.cvtColor(img, cv2.COLOR_BGR2RGB), dtype=np.uint8)


def depth_noise(z: F32, rng: np.random.Generator) -> F32:
    """Axial noise of a structured-light sensor: sigma = 1.2 mm + 1.9 mm * (z - 0.4)^2."""
    finite = np.where(np.isfinite(z), z, 0.0).astype(np.float32)
    sigma = 0.0012 + 0.0019 * (finite - DEPTH_MIN_M) ** 2
    return (finite + rng.standard_normal(z.shape, dtype=np.float32) * sigma).astype(np.float32)


def depth_holes(z: F32, rng: np.random.Generator) -> NDArray[np.bool_]:
    """Pixels with no return: at depth edges (shadowing of the projector), in random blobs."""
    finite = np.where(np.isfinite(z), z, 100.0).astype(np.float32)
    gx = np.abs(np.diff(finite, axis=1, prepend=finite[:, :1]))
    gy = np.abs(np.diff(finite, axis=0, prepend=finite[:1]))
    jump = ((gx > 0.03 * finite) | (gy > 0.03 * finite)).astype(np.uint8)
    edge = cv2.dilate(jump, np.ones((3, 3), np.uint8)) > 0
    blobs = (
        cv2.resize(
            rng.random((z.shape[0] // 16, z.shape[1] // 16)).astype(np.float32),
            (z.shape[1], z.shape[0]),
            interpolation=cv2.INTER_LINEAR,
        )
        < 0.04
    )
    speckle = rng.random(z.shape) < 0.004
    return np.asarray(edge | blobs | speckle)


def depth_to_mm(z: F32, holes: NDArray[np.bool_] | None) -> U16:
    valid = np.isfinite(z) & (z >= DEPTH_MIN_M) & (z <= DEPTH_MAX_M)
    if holes is not None:
        valid &= ~holes
    mm = np.where(valid, np.rint(np.where(valid, z, 0) * 1000), 0)
    return np.asarray(mm, dtype=np.uint16)
