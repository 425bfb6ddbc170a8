"""Prefect task: locate one user photo in an environment's current map."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from prefect import task
from prefect.cache_policies import NO_CACHE

from tasks.locate.locate import locate_photo


@task(name="locate", cache_policy=NO_CACHE)
def locate_task(warehouse: Path, env_id: str, photo: Path, model_version: str | None,
                deblur: str, top_k: int) -> dict[str, Any]:
    return locate_photo(warehouse, env_id, photo, model_version, deblur, top_k).to_dict()
