"""The pipeline's stages: the code each depends on and the tables each writes."""

from __future__ import annotations

from tasks.warehouse.stages import StageSpec

_COMMON = ("tasks/transforms", "tasks/frame_codec", "schemas")
INGEST = StageSpec("ingest", ("tasks/ingest", "tasks/logs", *_COMMON), ("frames", "scans"))
POSES = StageSpec("poses", ("tasks/poses", *_COMMON), ("poses",))
DEBLUR = StageSpec("deblur", ("tasks/deblur", *_COMMON), ("deblurred",))
SEGMENT = StageSpec("segment", ("tasks/segment", *_COMMON), ("segments",))
MAP = StageSpec("map", ("tasks/mapping", *_COMMON), ("voxels", "instances", "instance_matches"))
CROPS = StageSpec("crops", ("tasks/crops", "tasks/mapping", *_COMMON), ("crops",))
IMPORT_CROPS = StageSpec(
    "import_crops", ("tasks/import_crops", "tasks/photos", *_COMMON), ("crops", "photo_links")
)

TRAIN = StageSpec(
    "train", ("tasks/train", "tasks/encoders", "tasks/datasets", *_COMMON), ("models",)
)
FRAMING = StageSpec(
    "framing", ("tasks/encoders", "tasks/datasets", *_COMMON), ("photo_framing",)
)
EMBED = StageSpec("embed", ("tasks/encoders", "tasks/datasets", *_COMMON), ("embeddings",))
EVALUATE = StageSpec(
    "evaluate",
    ("tasks/evaluate", "tasks/datasets", *_COMMON),
    ("eval_runs", "eval_ranks", "eval_results"),
)

STAGES: dict[str, StageSpec] = {
    s.name: s
    for s in (INGEST, POSES, DEBLUR, SEGMENT, MAP, CROPS, IMPORT_CROPS, TRAIN, FRAMING, EMBED,
              EVALUATE)
}
#: Stage order of `bridgenav run`; forcing one stage forces every later one.
PIPELINE_ORDER = ("ingest", "poses", "deblur", "segment", "map", "crops")
