"""The environment's current data, the model that embeds it, and its crop and photo vectors.

Crop and photo embeddings come from the embeddings table when ``bridgenav embed`` has stored
them for this model and map; otherwise they are computed in memory (and not written back, which
is the embed stage's job), ``embeddings_source`` says so and a warning names the command that
would store them.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from functools import cached_property

import numpy as np
from numpy.typing import NDArray

from tasks.datasets import EnvData, load_env_data
from tasks.encoders.base import Encoder
from tasks.encoders.embed import embed_images, embed_photos
from tasks.encoders.framing import frame_photos
from tasks.encoders.preprocess import Image
from tasks.encoders.versions import PRETRAINED, encoder_for, read_embeddings
from tasks.frame_codec import DecodedImages
from tasks.models_query import newest_models
from tasks.warehouse.location import WarehouseRoot

F32 = NDArray[np.float32]
I32 = NDArray[np.int32]

#: Trained methods in the order a model is picked when none is named.
PREFERRED_METHODS = ("crossia", "crossia_dann", "simview")

log = logging.getLogger(__name__)


def resolve_model_version(warehouse: WarehouseRoot, env_id: str, map_version: str,
                          requested: str | None) -> str:
    """The requested version, else the newest model of the first preferred method trained on
    this map, else the pretrained encoder."""
    if requested:
        return requested
    newest = newest_models(warehouse, env_id, map_version)
    for method in PREFERRED_METHODS:
        if method in newest:
            return str(newest[method]["model_version"])
    return PRETRAINED


class LocateContext:
    """One environment's current data with the model chosen for it, embedding lazily."""

    def __init__(self, warehouse: WarehouseRoot, env_id: str, model_version: str | None,
                 deblur: str) -> None:
        self.warehouse = warehouse
        self.data: EnvData = load_env_data(warehouse, env_id, deblur)
        self.model_version = resolve_model_version(warehouse, env_id, self.data.map_version,
                                                   model_version)
        self._encoder = encoder_for(warehouse, env_id, self.model_version)
        self.size = self._encoder.size
        self.weights_fp = self._encoder.weights_fp
        self.embeddings_source = "stored"

    @cached_property
    def encoder(self) -> Encoder:
        return self._encoder.load()

    @property
    def env_id(self) -> str:
        return self.data.env_id

    @cached_property
    def _stored(self) -> dict[str, F32]:
        try:
            return read_embeddings(self.warehouse, self.env_id, self.model_version,
                                   self.data.map_version)
        except FileNotFoundError:
            return {}

    def embed_photos(self, photos: Sequence[Image]) -> F32:
        """The model's embeddings of photos, close-ups judged by the pretrained encoder."""
        ref = self.reference
        framing = frame_photos(photos, ref.crop_vectors, ref.encoder, size=ref.size)
        if ref is self:
            return framing.vectors
        return embed_photos(self.encoder, photos, size=self.size, close_up=framing.close_up)

    @cached_property
    def reference(self) -> LocateContext:
        """The pretrained encoder's context, whose crop vectors framing judges photos by."""
        if self.model_version == PRETRAINED:
            return self
        return LocateContext(self.warehouse, self.env_id, PRETRAINED, self.data.deblur)

    def vectors(
        self, ids: list[str], jpegs: Callable[[], list[bytes]], photos: bool = False
    ) -> F32:
        """Unit vectors of crops or (`photos`) photos: the stored ones, or all computed from the
        JPEGs (fetched only then)."""
        if ids and all(i in self._stored for i in ids):
            return np.stack([self._stored[i] for i in ids]).astype(np.float32)
        if self.embeddings_source == "stored":
            log.warning("embeddings of %s for map %s are not all stored: computing them now; "
                        "`bridgenav embed --model %s` stores them", self.model_version,
                        self.data.map_version, self.model_version)
        self.embeddings_source = "computed"
        images = DecodedImages(jpegs())
        if photos:
            return self.embed_photos(images)
        return embed_images(self.encoder, images, size=self.size)

    @cached_property
    def crop_vectors(self) -> F32:
        crops = self.data.crops
        return self.vectors(crops["crop_id"].to_pylist(), crops["jpeg"].to_pylist)

    @cached_property
    def crop_instances(self) -> I32:
        return np.asarray(self.data.crops["instance_id"].to_numpy(), dtype=np.int32)

