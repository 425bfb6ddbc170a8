"""Prefect configured for offline, quiet, server-less local runs with state inside the warehouse.

Must run before the first ``import prefect``: Prefect reads these settings from the environment.
A user who has their own Prefect server sets PREFECT_API_URL and keeps it.
"""

from __future__ import annotations

import os
from pathlib import Path

from tasks.warehouse.location import open_warehouse


def warehouse_root(explicit: Path | str | None = None) -> Path:
    """--warehouse, else $BRIDGENAV_WAREHOUSE, else ./warehouse (absolute); a local folder."""
    root = open_warehouse(explicit)
    if not isinstance(root, Path):
        raise ValueError(f"{root.url}: this needs a local warehouse folder, not a URL")
    return root


def configure_prefect(warehouse: Path, verbose: bool = False) -> None:
    home = warehouse / ".prefect"
    home.mkdir(parents=True, exist_ok=True)
    settings = {
        "PREFECT_HOME": str(home),
        "PREFECT_API_DATABASE_CONNECTION_URL": f"sqlite+aiosqlite:///{home / 'prefect.db'}",
        "PREFECT_SERVER_ANALYTICS_ENABLED": "false",
        "DO_NOT_TRACK": "1",
        "PREFECT_LOGGING_LEVEL": "INFO" if verbose else "WARNING",
        "PREFECT_LOGGING_TO_API_ENABLED": "false" if not verbose else "true",
        "PREFECT_SERVER_EPHEMERAL_STARTUP_TIMEOUT_SECONDS": "60",
        "PREFECT_LOCAL_STORAGE_PATH": str(home / "results"),
    }
    for key, value in settings.items():
        if key == "PREFECT_API_DATABASE_CONNECTION_URL" and os.environ.get("PREFECT_API_URL"):
            continue
        os.environ[key] = value
