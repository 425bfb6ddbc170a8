"""Prefect tasks: locate one user photo in an environment's current map, and calibrate the
"not in the map" threshold a model's answers use."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from prefect import task
from prefect.cache_policies import NO_CACHE

from tasks.locate.calibration import CalibrationError, calibration_for
from tasks.locate.context import LocateContext
from tasks.locate.locate import locate_photo
from tasks.warehouse.location import WarehouseRoot


@task(name="locate", cache_policy=NO_CACHE)
def locate_task(warehouse: WarehouseRoot, env_id: str, photo: Path, model_version: str | None,
                deblur: str, top_k: int) -> dict[str, Any]:
    return locate_photo(warehouse, env_id, photo, model_version, deblur, top_k).to_dict()


@task(name="calibrate-locate", cache_policy=NO_CACHE)
def calibrate_locate_task(warehouse: WarehouseRoot, env_id: str, model_version: str,
                          deblur: str) -> dict[str, Any]:
    """The model's stored calibration when its inputs are unchanged, else a new one; an
    environment with too few query photos or instances is reported, not failed."""
    try:
        return calibration_for(LocateContext(warehouse, env_id, model_version, deblur)).to_dict()
    except CalibrationError as exc:
        return {"model_version": model_version, "skipped": str(exc)}
