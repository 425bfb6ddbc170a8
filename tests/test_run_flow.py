"""`bridgenav run` on a real 7-Scenes log: raw to crops, cached stage by stage."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import pytest
from conftest import require_data
from pydantic import ValidationError

from flows.run import forced, run_flow
from tasks.logs.fixtures import sevenscenes_to_log
from tasks.logs.manifest import LogEntry
from tasks.warehouse.catalog import connect
from tasks.warehouse.store import read_table

STAGES = ("ingest", "poses", "segment", "crops")


@pytest.fixture(scope="module")
def kitchen_log(tmp_path_factory: pytest.TempPathFactory) -> LogEntry:
    src = require_data("sevenscenes-redkitchen")
    out = tmp_path_factory.mktemp("log") / "kitchen.bag"
    sevenscenes_to_log(src, out, "ros1", with_tf=True, n_frames=45, compressed=True)
    return LogEntry(out, "robot1", "kitchen", "kitchen")


def _cached(summary: dict[str, object]) -> dict[str, bool]:
    log = summary["logs"]["kitchen"]  # type: ignore[index]
    out = {s: bool(log[s]["cached"]) for s in STAGES}
    out["map"] = bool(summary["maps"]["kitchen"]["cached"])  # type: ignore[index]
    return out


def test_run_caches_every_stage_and_reruns_only_downstream_of_a_change(
    kitchen_log: LogEntry, tmp_path: Path
) -> None:
    first = run_flow(warehouse=tmp_path, logs=[kitchen_log], progress=False)
    assert not any(_cached(first).values())
    crops = first["logs"]["kitchen"]["crops"]["rows"]
    assert crops > 0 and first["maps"]["kitchen"]["instances"] > 0
    sheet = cv2.imread(str(tmp_path / "reports" / "kitchen" / "crops-kitchen.jpg"))
    n_instances = first["logs"]["kitchen"]["crops"]["instances_with_crops"]
    assert sheet is not None and sheet.shape[0] == 30 + 96 * n_instances  # a row per instance

    again = run_flow(warehouse=tmp_path, logs=[kitchen_log], progress=False)
    assert all(_cached(again).values())

    changed = run_flow(
        warehouse=tmp_path,
        logs=[kitchen_log],
        segment_params={"min_segment_area_px": 400},
        progress=False,
    )
    assert _cached(changed) == {
        "ingest": True,
        "poses": True,
        "segment": False,
        "map": False,
        "crops": False,
    }
    assert changed["maps"]["kitchen"]["map_version"] != first["maps"]["kitchen"]["map_version"]

    # a pose parameter (`--set poses.planar=off`) re-runs poses and everything after them
    replanned = run_flow(warehouse=tmp_path, logs=[kitchen_log], pose_params={"planar": "off"},
                         segment_params={"min_segment_area_px": 400}, progress=False)
    after_poses = ("poses", "segment", "map", "crops")
    assert _cached(replanned) == {"ingest": True} | dict.fromkeys(after_poses, False)
    with pytest.raises(ValidationError, match="planr"):
        run_flow(warehouse=tmp_path, logs=[kitchen_log], pose_params={"planr": "off"},
                 progress=False)

    con = connect(tmp_path)
    try:
        n_frames = con.execute("SELECT count(*) FROM frames").fetchone()
        by_source = con.execute("SELECT DISTINCT source FROM poses").fetchall()
        statuses = con.execute(
            "SELECT stage, count(*) FILTER (WHERE status = 'done') FROM stage_runs GROUP BY 1"
        ).fetchall()
    finally:
        con.close()
    assert n_frames == (45,)
    assert by_source == [("odometry",)] or by_source == [("tf",)]
    done = dict(statuses)
    assert done["ingest"] == 1 and done["poses"] == 2 and done["segment"] == 3


def test_force_recomputes_a_stage_and_everything_after_it() -> None:
    assert [forced(s, "segment") for s in ("ingest", "poses", "segment", "map", "crops")] == [
        False,
        False,
        True,
        True,
        True,
    ]
    assert not forced("crops", None)
    with pytest.raises(ValueError, match="unknown stage"):
        forced("map", "segmentation")


def test_the_map_benchmark_runs_the_stages_with_the_parameters_given(
    kitchen_log: LogEntry, tmp_path: Path
) -> None:
    """`bench map --set` reaches the stages: a segment size limit nothing passes leaves the map
    empty and cuts no crops, where the defaults give both."""
    from tasks.bench_map import run_pipeline_timed

    plain = run_pipeline_timed(tmp_path / "plain", kitchen_log, "none")
    assert plain["instances"] > 0 and plain["crops"] > 0
    huge = {"segment": {"min_segment_area_px": 10**7}}
    limited = run_pipeline_timed(tmp_path / "limited", kitchen_log, "none", params=huge)
    assert limited["instances"] == 0 and limited["crops"] == 0
    runs = connect(tmp_path / "limited").sql(
        "SELECT params_json FROM stage_runs WHERE stage = 'segment'"
    ).fetchall()
    assert [json.loads(p)["min_segment_area_px"] for (p,) in runs] == [10**7]


def _stage_runs(warehouse: Path) -> dict[str, int]:
    runs = read_table(warehouse, "stage_runs", filters=[("status", "=", "done")])
    stages = runs["stage"].to_pylist()
    return {s: stages.count(s) for s in set(stages)}


def test_a_stage_runs_on_its_own_with_nothing_after_it(
    kitchen_log: LogEntry, tmp_path: Path
) -> None:
    """`bridgenav segment|map` stop after their stage; the stages before come from the cache."""
    segmented = run_flow(warehouse=tmp_path, logs=[kitchen_log], until="segment", progress=False)
    assert list(segmented["logs"]["kitchen"]) == ["ingest", "poses", "segment"]
    assert segmented["maps"] == {}
    assert _stage_runs(tmp_path) == {"ingest": 1, "poses": 1, "segment": 1}

    mapped = run_flow(warehouse=tmp_path, logs=[kitchen_log], until="map", progress=False)
    assert all(mapped["logs"]["kitchen"][s]["cached"] for s in ("ingest", "poses", "segment"))
    assert not mapped["maps"]["kitchen"]["cached"] and "crops" not in mapped["logs"]["kitchen"]

    # a segmentation parameter given to `bridgenav segment` re-runs segmentation only
    resegmented = run_flow(warehouse=tmp_path, logs=[kitchen_log], until="segment",
                           segment_params={"min_segment_area_px": 400}, progress=False)
    assert not resegmented["logs"]["kitchen"]["segment"]["cached"]
    assert _stage_runs(tmp_path) == {"ingest": 1, "poses": 1, "segment": 2, "map": 1}

    whole = run_flow(warehouse=tmp_path, logs=[kitchen_log],
                     segment_params={"min_segment_area_px": 400}, progress=False)
    assert whole["logs"]["kitchen"]["segment"]["cached"]
    assert not whole["maps"]["kitchen"]["cached"] and whole["logs"]["kitchen"]["crops"]["rows"]
    assert whole["maps"]["kitchen"]["map_version"] != mapped["maps"]["kitchen"]["map_version"]

    with pytest.raises(ValueError, match="cannot stop after stage 'poses'"):
        run_flow(warehouse=tmp_path, logs=[kitchen_log], until="poses", progress=False)
    with pytest.raises(ValueError, match="no deblur stage"):
        run_flow(warehouse=tmp_path, logs=[kitchen_log], until="deblur", progress=False)
