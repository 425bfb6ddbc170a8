"""The report's sections; each one says briefly that there is no data yet when its tables are
empty, so a report can be written at any point of the pipeline."""

from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image

from tasks.locate.calibration import calibration_path, load_calibration
from tasks.report import data, figures, page
from tasks.report.analysis import Retrieval, choose_queries, pca_2d, retrieve, subsample

LATENT_MODELS = 6
LATENT_CROPS = 1500
LATENT_PHOTOS = 600
SAMPLE_QUERIES = 6
TOP_K = 5
THUMB_PX = 120


@dataclass(frozen=True)
class Context:
    wh: data.Warehouse
    env_id: str
    map_version: str | None
    metrics: list[data.MetricRow]
    links: dict[str, int]  # object name -> instance
    crop_instance: dict[str, int]
    models: list[tuple[str, str]]  # (model_version, method) with embeddings of the map


def load_context(wh: data.Warehouse, env_id: str, run_ids: list[str] | None) -> Context:
    map_ver = data.map_version(wh, env_id)
    if map_ver is None:
        return Context(wh, env_id, None, data.metric_rows(wh, env_id, run_ids), {}, {}, [])
    return Context(wh, env_id, map_ver, data.metric_rows(wh, env_id, run_ids),
                   data.links(wh, env_id, map_ver), data.crop_instances(wh, env_id, map_ver),
                   data.embedded_models(wh, env_id, map_ver))


def _fmt(value: float | None, digits: int = 3) -> str:
    return "–" if value is None else f"{value:.{digits}f}"


METRIC_HEADERS = ("method", "shots", "deblur", "SR", "MRR", "MR", "mean rank", "queries",
                  "ties", "link source", "wall time (s)", "run")
METRIC_NUMERIC = (False, True, False, True, True, True, True, True, True, False, True, False)


def metric_cells(r: data.MetricRow) -> list[str]:
    return [r.label, "–" if r.shots is None else str(r.shots), r.deblur, _fmt(r.sr),
            _fmt(r.mrr), _fmt(r.mr), _fmt(r.mean_rank, 2), str(r.n_queries),
            str(r.n_tied_queries), r.link_source, _fmt(r.wall_s, 1), r.run_id]


def metrics_section(ctx: Context) -> page.Section:
    title = "Retrieval metrics"
    if not ctx.metrics:
        return page.Section("metrics", title, page.note("No evaluation runs yet."))
    rows = [metric_cells(r) for r in ctx.metrics]
    return page.Section("metrics", title, page.table(METRIC_HEADERS, rows, METRIC_NUMERIC)
                        + page.caption(
        "SR: share of queries whose object ranks first; MRR: mean reciprocal rank; "
        "MR = 1/MRR; ties: queries whose true instance shares its score (ties count against "
        "it). Wall time is the evaluation stage's, when it was recorded."))


def curves_section(ctx: Context) -> page.Section:
    title = "Training curves"
    curves = data.training_curves(ctx.wh, ctx.env_id)
    if not curves:
        return page.Section("curves", title, page.note("No trained models yet."))
    return page.Section("curves", title, page.image(figures.curves_png(curves), "loss curves")
                        + page.caption("Mean loss per epoch of each model (newest models)."))


def latent_section(ctx: Context) -> page.Section:
    title = "Latent space"
    if ctx.map_version is None or not ctx.models:
        return page.Section("latent", title, page.note("No embeddings of the current map yet."))
    targets = set(ctx.links.values())
    panels = []
    for model_version, method in ctx.models[:LATENT_MODELS]:
        emb = data.embeddings(ctx.wh, ctx.env_id, model_version, ctx.map_version)
        known = [i for i, c in enumerate(emb.crop_ids) if c in ctx.crop_instance]
        crops = np.asarray(known)[subsample(len(known), LATENT_CROPS)].astype(np.int64)
        photos = subsample(len(emb.photo_ids), LATENT_PHOTOS)
        if not len(crops) or not len(photos):
            continue
        crop_xy, photo_xy = pca_2d(emb.crops[crops], emb.photos[photos])
        is_target = np.array([ctx.crop_instance[emb.crop_ids[i]] in targets for i in crops])
        name = data.method_label(method)
        label = name if model_version == method else f"{name}\n{model_version}"
        panels.append(figures.LatentPanel(label, crop_xy, is_target, photo_xy))
    if not panels:
        return page.Section("latent", title, page.note("No crop and photo embeddings yet."))
    return page.Section("latent", title, page.image(figures.latent_png(panels), "latent space")
                        + page.caption(
        f"PCA of crop and photo embeddings per model (up to {LATENT_CROPS} crops and "
        f"{LATENT_PHOTOS} photos each). Grey: robot crops; blue: robot crops of the "
        f"{len(targets)} photographed targets; orange: photos."))


def _best_model(ctx: Context) -> tuple[str, str, str | None] | None:
    """(model_version, method, run_id) of the best evaluated model with embeddings, else the
    last embedded model in method order."""
    embedded = dict(ctx.models)
    runs = [r for r in ctx.metrics if r.model_version in embedded
            and r.map_version == ctx.map_version]
    if runs:
        best = max(runs, key=lambda r: (r.mrr, r.sr))
        return str(best.model_version), best.method, best.run_id
    if ctx.models:
        model_version, method = ctx.models[-1]
        return model_version, method, None
    return None


def _thumbnail(jpeg: bytes) -> bytes:
    with Image.open(io.BytesIO(jpeg)) as im:
        rgb = im.convert("RGB")
    rgb.thumbnail((THUMB_PX, THUMB_PX))
    buf = io.BytesIO()
    rgb.save(buf, format="PNG", optimize=True)
    return buf.getvalue()


def _tile(jpeg: bytes | None, css: str, lines: list[str]) -> str:
    img = page.image(_thumbnail(jpeg), lines[0], css="") if jpeg else ""
    return f'<div class="tile {css}">{img}{"<br>".join(page.text(t) for t in lines)}</div>'


def _retrieval_rows(ctx: Context, map_ver: str, results: list[Retrieval]) -> str:
    crop_ids = sorted({h.crop_id for r in results for h in r.hits})
    crops = data.crop_jpegs(ctx.wh, ctx.env_id, map_ver, crop_ids)
    photos = data.photo_jpegs(ctx.wh, ctx.env_id, [r.photo.photo_id for r in results])
    names = {inst: name for name, inst in ctx.links.items()}
    rows = []
    for r in results:
        run = f" (run: {r.run_rank})" if r.run_rank is not None else ""
        tiles = [_tile(photos.get(r.photo.photo_id), "query",
                       [f"query: {r.photo.object_name}",
                        f"true #{r.true_instance}, rank {r.true_rank}{run}"])]
        for h in r.hits:
            ok = h.instance_id == r.true_instance
            label = f"#{h.instance_id} {names.get(h.instance_id, '')}".strip()
            tiles.append(_tile(crops.get(h.crop_id), "correct" if ok else "",
                               [label, f"score {h.score:.3f}" + (" ✓" if ok else "")]))
        rows.append('<div class="topk">' + "".join(tiles) + "</div>")
    return "".join(rows)


def retrieval_section(ctx: Context) -> page.Section:
    title = f"Top-{TOP_K} retrieval of sample queries"
    best = _best_model(ctx)
    if ctx.map_version is None or best is None or not ctx.links:
        return page.Section("retrieval", title, page.note(
            "No embedded model, linked targets and query photos yet."))
    model_version, method, run_id = best
    emb = data.embeddings(ctx.wh, ctx.env_id, model_version, ctx.map_version)
    keep = [i for i, c in enumerate(emb.crop_ids) if c in ctx.crop_instance]
    index = {p: i for i, p in enumerate(emb.photo_ids)}
    photos = [p for p in data.query_photos(ctx.wh, ctx.env_id) if p.photo_id in index]
    ranks = data.query_ranks(ctx.wh, ctx.env_id, run_id) if run_id else {}
    chosen = choose_queries(photos, sorted(ctx.links), ranks, SAMPLE_QUERIES)
    if not keep or not chosen:
        return page.Section("retrieval", title, page.note(
            "No query photos of linked targets with embeddings yet."))
    crop_ids = [emb.crop_ids[i] for i in keep]
    instance = np.array([ctx.crop_instance[c] for c in crop_ids], np.int32)
    results = [retrieve(p, emb.photos[index[p.photo_id]], emb.crops[keep], crop_ids, instance,
                        ctx.links[p.object_name], ranks.get(p.photo_id), TOP_K)
               for p in chosen]
    source = f" evaluated in run {run_id}" if run_id else ""
    model_name = data.method_label(method) + ("" if model_version == method
                                              else f" ({model_version})")
    return page.Section("retrieval", title, page.caption(
        f"Model: {model_name}{source}. Each row: the query "
        f"photo, then the {TOP_K} best instances (an instance scores the cosine similarity of "
        "its best crop, shown); green border: the photographed object. The query's caption "
        "gives the true instance's rank here and in the evaluation run.")
        + _retrieval_rows(ctx, ctx.map_version, results))


def map_section(ctx: Context, ground_truth: Path | None) -> page.Section:
    title = "Top-down map"
    if ctx.map_version is None:
        return page.Section("map", title, page.note("No map yet."))
    layers = data.map_layers(ctx.wh, ctx.env_id, ctx.map_version)
    if layers.empty:
        return page.Section("map", title, page.note(
            f"Map {ctx.map_version} has no instances or voxels yet."))
    where = dict(zip(layers.instance_ids.tolist(), layers.centroids.tolist(), strict=True))
    targets = {name: (float(where[i][0]), float(where[i][1]))
               for name, i in sorted(ctx.links.items()) if i in where}
    truth, aligned = (data.targets_in_map_frame(ctx.wh, ctx.env_id, ground_truth)
                      if ground_truth is not None else ([], False))
    frame = "aligned to the map by the camera trajectory" if aligned else "in the world's frame"
    extra = f"; black crosses: {len(truth)} ground-truth target centres, {frame}" if truth else ""
    return page.Section("map", title, page.image(
        figures.map_png(layers, targets, truth), "top-down map") + page.caption(
        f"Map {ctx.map_version}: {len(layers.instance_ids)} instance centroids, "
        f"{len(targets)} linked targets (red stars){extra}. Underneath, occupancy voxels "
        f"({layers.voxel_size:g} m) seen from above."))


def quality_section(ctx: Context) -> page.Section:
    title = "Data quality"
    q = data.quality(ctx.wh, ctx.env_id, ctx.map_version)
    if q.empty:
        return page.Section("quality", title, page.note("No frames or crops yet."))
    empty = int((q.crops_per_instance == 0).sum())
    return page.Section("quality", title, page.image(figures.quality_png(q), "data quality")
                        + page.caption(
        f"{len(q.frame_blur)} frames with a blur score, {len(q.crop_blur)} crops with one; "
        f"{empty} of {len(q.crops_per_instance)} instances have no crop. Blur score: variance "
        "of the Laplacian (higher is sharper)."))


LOCATE_HEADERS = ("model", "method", "threshold", "precision (in map)", "recall (in map)",
                  "precision (not in map)", "recall (not in map)", "queries in map",
                  "queries not in map", "top-1 accuracy", "calibration queries")
LOCATE_NUMERIC = (False, False) + (True,) * 9


def locate_section(ctx: Context) -> page.Section:
    title = 'Locate: the "not in the map" threshold'
    rows = []
    for model_version, method in ctx.models:
        c = load_calibration(calibration_path(ctx.wh.root, ctx.env_id, model_version))
        if c is None or c.map_version != ctx.map_version:
            continue
        rows.append([model_version, data.method_label(method), _fmt(c.threshold),
                     _fmt(c.precision), _fmt(c.recall), _fmt(c.absent_precision),
                     _fmt(c.absent_recall), str(c.n_in_map), str(c.n_not_in_map),
                     _fmt(c.top1_accuracy), str(c.n_calibration)])
    if not rows:
        return page.Section("locate", title, page.note("No calibrated model for this map yet."))
    return page.Section("locate", title, page.table(LOCATE_HEADERS, rows, LOCATE_NUMERIC)
                        + page.caption(
        "Threshold on the best instance score, chosen on one half of the query photos and "
        "measured on the other half. In map: queries whose object has its instance; not in "
        "map: the same queries with that instance removed from the candidates (an object the "
        "map does not hold). Precision and recall are of the answer \"in the map\" (score at "
        "or above the threshold) and of \"not in the map\"; top-1 accuracy says how often the "
        "best instance is the right one."))
