"""Shared test setup: Prefect state in a per-session temporary folder, the shared data root."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import pytest

from flows.prefect_env import configure_prefect

_SESSION_HOME = Path(tempfile.mkdtemp(prefix="bridgenav-tests-"))
configure_prefect(_SESSION_HOME / "prefect-warehouse")

DATA_ROOT = Path(
    os.environ.get("BRIDGENAV_DATA", Path(__file__).resolve().parents[2] / "shared" / "data")
)


@pytest.fixture(scope="session")
def data_root() -> Path:
    return DATA_ROOT


def require_data(*parts: str) -> Path:
    """Path under the shared data root, or skip the test when that data is absent."""
    path = DATA_ROOT.joinpath(*parts)
    if not path.exists():
        pytest.skip(f"shared data {path} is absent (set BRIDGENAV_DATA)")
    return path
