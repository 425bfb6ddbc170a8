"""Prefect task: one evaluation run (a method on an environment's current data) into the
eval_runs / eval_ranks / eval_results tables."""

from __future__ import annotations

import time
from typing import Any

import duckdb
import numpy as np
import pyarrow as pa
from prefect import task
from prefect.cache_policies import NO_CACHE

from tasks.datasets import EnvData, load_env_data
from tasks.encoders.versions import PRETRAINED, embeddings_fingerprint, read_embeddings
from tasks.evaluate.ranking import metrics_from_ranks, rank_queries
from tasks.evaluate.sift import sift_scores
from tasks.evaluate.tables import EvalRunInfo, build_eval_tables
from tasks.frame_codec import DecodedImages
from tasks.stage_specs import EVALUATE
from tasks.warehouse.fingerprint import code_version
from tasks.warehouse.location import WarehouseRoot
from tasks.warehouse.stages import StageKey, run_stage, stage_fingerprint


def query_set(data: EnvData) -> tuple[pa.Table, np.ndarray]:
    """The query photos of linked objects and each one's true instance."""
    q = data.photo_split("query")
    if q.num_rows == 0:
        raise ValueError(f"environment {data.env_id!r} has no query photos of linked objects")
    return q, np.array([data.links[n] for n in q["object_name"].to_pylist()], np.int32)


def similarity(
    warehouse: WarehouseRoot,
    data: EnvData,
    queries: pa.Table,
    method: str,
    model_version: str | None,
    sift_keypoints: int,
    progress: bool,
) -> np.ndarray:
    if method == "sift":
        crops = data.crop_images()
        photos = DecodedImages(data.photo_jpegs(queries["photo_id"].to_pylist()))
        return sift_scores(photos, crops, max_keypoints=sift_keypoints)
    emb = read_embeddings(warehouse, data.env_id, model_version or PRETRAINED, data.map_version)
    q = np.stack([emb[i] for i in queries["photo_id"].to_pylist()])
    c = np.stack([emb[i] for i in data.crops["crop_id"].to_pylist()])
    return np.asarray(q @ c.T, dtype=np.float32)


@task(name="evaluate", cache_policy=NO_CACHE)
def evaluate_task(
    warehouse: WarehouseRoot,
    env_id: str,
    method: str,
    model_version: str | None,
    shots: int | None,
    deblur: str,
    sift_keypoints: int,
    force: bool,
    progress: bool,
) -> dict[str, Any]:
    data = load_env_data(warehouse, env_id, deblur)
    queries, truth = query_set(data)
    inputs = {**data.fingerprints(), "model": model_version or method}
    if method != "sift":
        inputs["embeddings"] = embeddings_fingerprint(
            warehouse, env_id, model_version or PRETRAINED, data.map_version
        )
    params = {
        "method": method,
        "deblur": deblur,
        "shots": shots,
        **({"sift_keypoints": sift_keypoints} if method == "sift" else {}),
    }
    run_id = f"{method}-{stage_fingerprint(EVALUATE, inputs, params, 0)[:12]}"
    values = {"env_id": env_id, "run_id": run_id}
    names = {v: k for k, v in data.links.items()}

    def compute(fp: str) -> tuple[dict[str, pa.Table], dict[str, Any]]:
        t0 = time.perf_counter()
        sim = similarity(warehouse, data, queries, method, model_version, sift_keypoints, progress)
        t1 = time.perf_counter()
        con = duckdb.connect()
        ranks = rank_queries(
            sim,
            data.crops["instance_id"].to_numpy().astype(np.int32),
            truth,
            queries["photo_id"].to_pylist(),
            con=con,
        )
        metrics = metrics_from_ranks(ranks, con=con)
        con.close()
        info = EvalRunInfo(
            env_id=env_id,
            run_id=run_id,
            method=method,
            deblur=deblur,
            link_source=data.link_source.split("+")[0]
            if data.link_source != "none"
            else "ground_truth",
            map_version=data.map_version,
            code_version=code_version(),
            seed=0,
            created_ns=time.time_ns(),
            fingerprint=fp,
            model_version=model_version,
            shots=shots,
            input_fingerprints=inputs,
        )
        tables = build_eval_tables(info, ranks, metrics, object_names=names)
        detail = {
            **metrics,
            "similarity_s": round(t1 - t0, 2),
            "ranking_s": round(time.perf_counter() - t1, 2),
        }
        return tables, detail

    outcome = run_stage(
        warehouse,
        EVALUATE,
        StageKey(env_id),
        inputs=inputs,
        params=params,
        seed=0,
        compute=compute,
        force=force,
        partition=values,
    )
    return {
        "run_id": run_id,
        "cached": outcome.cached,
        "method": method,
        "model_version": model_version,
        "shots": shots,
        "deblur": deblur,
        "link_source": data.link_source,
        **outcome.detail,
    }
