"""The framing stage: each linked photo of an environment judged close-up or not, once per map.

Its table, photo_framing, is what every model's embed stage reads, so the judgement (made with
the reference encoder, see framing.py) is computed once per crops and photos, not per model.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pyarrow as pa

from tasks.datasets import EnvData
from tasks.encoders.build import lite0_weights_path
from tasks.encoders.embed import PHOTO_SCALES, embed_images
from tasks.encoders.framing import CLOSE_UP_MARGIN, frame_photos, reference_encoder
from tasks.encoders.versions import PRETRAINED_SIZE
from tasks.frame_codec import DecodedImages
from tasks.stage_specs import FRAMING
from tasks.warehouse.fingerprint import fingerprint_file
from tasks.warehouse.location import WarehouseRoot
from tasks.warehouse.stages import StageKey, run_stage
from tasks.warehouse.store import read_partition


@dataclass(frozen=True)
class Framing:
    close_up: dict[str, bool]  # photo_id -> embedded whole
    fingerprint: str
    #: The reference encoder's crop vectors (crops in table order) when this call computed the
    #: framing: the pretrained model's own crop embeddings, which its embed stage reuses.
    reference_crops: np.ndarray | None = None

    def mask(self, photo_ids: list[str]) -> np.ndarray:
        missing = [p for p in photo_ids if p not in self.close_up]
        if missing:
            raise KeyError(f"photos {missing[:3]} have no framing; re-run `bridgenav embed`")
        return np.array([self.close_up[p] for p in photo_ids], dtype=bool)


def photo_framing(
    warehouse: WarehouseRoot, data: EnvData, force: bool = False, progress: bool = False
) -> Framing:
    """The stored framing of `data`'s photos against its crops, computed first if missing."""
    values = {"env_id": data.env_id, "map_version": data.map_version}
    fps = data.fingerprints()
    inputs = {
        "crops": fps["crops"],
        "photos": fps["photos"],
        "reference_weights": fingerprint_file(lite0_weights_path()),
    }
    params = {"size": PRETRAINED_SIZE, "scales": list(PHOTO_SCALES), "margin": CLOSE_UP_MARGIN}

    computed: list[np.ndarray] = []

    def compute(fp: str) -> tuple[dict[str, pa.Table], dict[str, int]]:
        ids = data.photos["photo_id"].to_pylist()
        photos = DecodedImages(data.photo_jpegs(ids))
        encoder = reference_encoder()
        crops = embed_images(encoder, data.crop_images(), size=PRETRAINED_SIZE, progress=progress)
        computed.append(crops)
        framed = frame_photos(photos, crops, encoder, progress=progress)
        n = len(ids)
        table = pa.table(
            {
                "robot_id": pa.nulls(n, pa.string()),
                "env_id": [data.env_id] * n,
                "map_version": [data.map_version] * n,
                "photo_id": ids,
                "close_up": pa.array(framed.close_up, pa.bool_()),
                "whole_score": pa.array(framed.whole_score, pa.float32()),
                "centre_score": pa.array(framed.centre_score, pa.float32()),
                "fingerprint": [fp] * n,
            }
        )
        return {"photo_framing": table}, {"photos": n, "close_ups": int(framed.close_up.sum())}

    outcome = run_stage(warehouse, FRAMING, StageKey(data.env_id), inputs=inputs, params=params,
                        seed=None, compute=compute, force=force, partition=values)
    stored = read_partition(warehouse, "photo_framing", values)
    close = dict(zip(stored["photo_id"].to_pylist(), stored["close_up"].to_pylist(), strict=True))
    return Framing(close, outcome.fingerprint, computed[0] if computed else None)
