"""The ingest benchmark builds and times every log kind."""

from __future__ import annotations

import json
from pathlib import Path

from ingest_fixtures import DATA, SEVENSCENES, require

from tasks.ingest.bench import bench_ingest


def test_bench_ingest_reports_every_kind(tmp_path: Path) -> None:
    require(SEVENSCENES)
    result = bench_ingest(tmp_path, DATA, n_frames=8)
    assert set(result) == {"ros1", "ros2", "mcap", "ros1_compressed", "7scenes"}
    for numbers in result.values():
        assert numbers["frames"] == 8
        assert numbers["frames_per_s"] > 0
    json.dumps(result)
