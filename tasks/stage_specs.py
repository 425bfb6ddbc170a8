"""The pipeline's stages: the code each depends on and the tables each writes."""

from __future__ import annotations

from tasks.warehouse.stages import StageSpec

INGEST = StageSpec("ingest", ("tasks/ingest", "tasks/logs", "tasks/transforms", "schemas"),
                   ("frames", "scans"))
POSES = StageSpec("poses", ("tasks/poses", "tasks/transforms", "schemas"), ("poses",))

STAGES: dict[str, StageSpec] = {s.name: s for s in (INGEST, POSES)}
