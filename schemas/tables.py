"""Arrow schemas of all warehouse tables, with a version each and the columns that partition them.

Every table carries ``robot_id`` and ``env_id`` (fleet keys) and ``fingerprint`` (the content hash
of what produced the rows).  ``robot_id`` is null on tables that are per environment rather than
per robot (photos, maps, models, evaluations).  Timestamps are int64 nanoseconds named ``*_ns``.
"""

from __future__ import annotations

from dataclasses import dataclass

import pyarrow as pa


class SchemaError(ValueError):
    """A table handed to a writer does not match its declared schema."""


@dataclass(frozen=True)
class TableSpec:
    name: str
    version: int
    schema: pa.Schema
    partition_by: tuple[str, ...]
    doc: str
    append_only: bool = False
    """Rows are only ever added, each one unique: readers and views take distinct rows, so
    merging a partition's files (see tasks/warehouse/compaction.py) never shows a row twice."""

    @property
    def arrow_schema(self) -> pa.Schema:
        return self.schema.with_metadata(
            {"bridgenav.table": self.name, "bridgenav.schema_version": str(self.version)}
        )


def _f(name: str, type_: pa.DataType, nullable: bool = False) -> pa.Field:
    return pa.field(name, type_, nullable=nullable)


ROBOT = _f("robot_id", pa.string())
ROBOT_OPT = _f("robot_id", pa.string(), nullable=True)
ENV = _f("env_id", pa.string())
LOG = _f("log_id", pa.string())
FP = _f("fingerprint", pa.string())
POSE7 = [_f(c, pa.float64()) for c in ("x", "y", "z", "qx", "qy", "qz", "qw")]

_SPECS = [
    TableSpec(
        "frames",
        2,
        pa.schema(
            [
                ROBOT,
                ENV,
                LOG,
                _f("frame_idx", pa.int32()),
                _f("stamp_ns", pa.int64()),
                _f("camera_frame", pa.string()),
                _f("width", pa.int32()),
                _f("height", pa.int32()),
                _f("fx", pa.float64()),
                _f("fy", pa.float64()),
                _f("cx", pa.float64()),
                _f("cy", pa.float64()),
                _f("rgb_format", pa.string()),  # 'jpeg' (passed through) or 'png' (lossless)
                _f("rgb", pa.binary()),
                _f("depth_stamp_ns", pa.int64(), nullable=True),
                # uint16 millimetres (0 = no reading) as tasks.frame_codec.encode_depth_mm writes
                _f("depth_mm", pa.binary(), nullable=True),
                _f("odom_pose", pa.list_(pa.float64(), 7), nullable=True),  # camera in odom frame
                _f("odom_source", pa.string(), nullable=True),  # 'odometry' | 'tf' | 'dataset'
                _f("blur_score", pa.float32(), nullable=True),  # variance of the Laplacian
                FP,
            ]
        ),
        ("env_id", "log_id"),
        "One row per RGB frame with its synchronised depth and odometry, images encoded.",
    ),
    TableSpec(
        "scans",
        2,
        pa.schema(
            [
                ROBOT,
                ENV,
                LOG,
                _f("scan_idx", pa.int32()),
                _f("stamp_ns", pa.int64()),
                _f("sensor_frame", pa.string()),
                _f("n_points", pa.int32()),
                _f("points", pa.binary()),  # float32 little-endian x, y, z triples, metres
                _f("t_camera_sensor", pa.list_(pa.float64(), 16), nullable=True),  # row-major 4x4
                # the sensor in the log's odometry frame at the scan's stamp: x y z qx qy qz qw
                _f("odom_pose", pa.list_(pa.float64(), 7), nullable=True),
                FP,
            ]
        ),
        ("env_id", "log_id"),
        "LiDAR scans of a log (point clouds), the input of KISS-ICP.",
    ),
    TableSpec(
        "poses",
        1,
        pa.schema(
            [
                ROBOT,
                ENV,
                LOG,
                _f("frame_idx", pa.int32()),
                _f("stamp_ns", pa.int64()),
                *POSE7,
                _f("source", pa.string()),
                FP,
            ]
        ),
        ("env_id", "log_id"),
        "Camera pose in the world frame for every frame, and which estimator gave it.",
    ),
    TableSpec(
        "deblurred",
        1,
        pa.schema(
            [
                ROBOT,
                ENV,
                LOG,
                _f("deblur", pa.string()),
                _f("frame_idx", pa.int32()),
                _f("rgb_format", pa.string()),
                _f("rgb", pa.binary()),
                _f("blur_score", pa.float32()),
                FP,
            ]
        ),
        ("env_id", "log_id", "deblur"),
        "Deblurred RGB frames of a log under one deblur method (absent for 'none').",
    ),
    TableSpec(
        "segments",
        1,
        pa.schema(
            [
                ROBOT,
                ENV,
                LOG,
                _f("deblur", pa.string()),
                _f("frame_idx", pa.int32()),
                _f("n_segments", pa.int32()),
                _f("labels_png", pa.binary()),  # uint16 label image, 0 = no object candidate
                FP,
            ]
        ),
        ("env_id", "log_id", "deblur"),
        "Per-frame object-candidate segments (label images) before fusion into the map.",
    ),
    TableSpec(
        "instances",
        1,
        pa.schema(
            [
                ROBOT_OPT,
                ENV,
                _f("map_version", pa.string()),
                _f("instance_id", pa.int32()),
                _f("voxel_count", pa.int32()),
                _f("cx", pa.float64()),
                _f("cy", pa.float64()),
                _f("cz", pa.float64()),
                _f("min_x", pa.float64()),
                _f("min_y", pa.float64()),
                _f("min_z", pa.float64()),
                _f("max_x", pa.float64()),
                _f("max_y", pa.float64()),
                _f("max_z", pa.float64()),
                _f("n_observations", pa.int32()),
                _f("class_name", pa.string(), nullable=True),
                FP,
            ]
        ),
        ("env_id", "map_version"),
        "Object instances of a map version: size, centroid, 3D box, how often seen.",
    ),
    TableSpec(
        "voxels",
        1,
        pa.schema(
            [
                ROBOT_OPT,
                ENV,
                _f("log_id", pa.string(), nullable=True),
                _f("map_version", pa.string()),
                _f("layer", pa.string()),  # 'instance' | 'occupied' | 'free'
                _f("voxel_size", pa.float32()),
                _f("ix", pa.int32()),
                _f("iy", pa.int32()),
                _f("iz", pa.int32()),
                _f("instance_id", pa.int32(), nullable=True),
                # mean observed surface point of an instance voxel (sharper silhouettes)
                _f("px", pa.float32(), nullable=True),
                _f("py", pa.float32(), nullable=True),
                _f("pz", pa.float32(), nullable=True),
                _f("hits", pa.int32(), nullable=True),  # depth points seen in an occupied voxel
                FP,
            ]
        ),
        ("env_id", "map_version"),
        "Voxels of a map version: instance labels and the occupancy/free-space layer.",
    ),
    TableSpec(
        "instance_matches",
        1,
        pa.schema(
            [
                ROBOT_OPT,
                ENV,
                _f("map_version", pa.string()),
                _f("instance_id", pa.int32(), nullable=True),  # null when gone
                _f("previous_map_version", pa.string(), nullable=True),  # null for a first map
                _f("previous_instance_id", pa.int32(), nullable=True),  # null when new
                _f("status", pa.string()),  # 'matched' | 'new' | 'gone'
                _f("overlap_iou", pa.float64(), nullable=True),
                _f("appearance_score", pa.float64(), nullable=True),  # histogram intersection
                # RGB histogram (4 bins a channel, sums to 1) of the instance's observed surface
                _f("color_hist", pa.list_(pa.float32()), nullable=True),
                FP,
            ]
        ),
        ("env_id", "map_version"),
        "How a map version's instances match the previous version's: kept id, new or gone.",
    ),
    TableSpec(
        "crops",
        1,
        pa.schema(
            [
                ROBOT,
                ENV,
                LOG,
                _f("map_version", pa.string()),
                _f("deblur", pa.string()),
                _f("crop_id", pa.string()),
                _f("frame_idx", pa.int32()),
                _f("stamp_ns", pa.int64()),
                _f("instance_id", pa.int32()),
                _f("x0", pa.int32()),
                _f("y0", pa.int32()),
                _f("x1", pa.int32()),
                _f("y1", pa.int32()),
                _f("visible_px", pa.int32()),
                _f("blur_score", pa.float32(), nullable=True),
                _f("jpeg", pa.binary()),
                FP,
            ]
        ),
        ("env_id", "map_version", "log_id"),
        "Square object crops cut from frames by the ray-cast instance masks (JPEG bytes).",
    ),
    TableSpec(
        "photos",
        1,
        pa.schema(
            [
                ROBOT_OPT,
                ENV,
                _f("photo_id", pa.string()),  # sha256 of the original file
                _f("object_name", pa.string()),
                _f("split", pa.string()),  # 'train' | 'query'
                _f("source_path", pa.string()),
                _f("width", pa.int32()),
                _f("height", pa.int32()),
                _f("exif_orientation", pa.int32(), nullable=True),
                _f("image_jpeg", pa.binary()),  # upright RGB
                _f("original", pa.binary()),
                _f("added_ns", pa.int64()),
                FP,
            ]
        ),
        ("env_id", "object_name"),
        "User photos of objects to find (training shots and queries), originals kept.",
    ),
    TableSpec(
        "photo_links",
        1,
        pa.schema(
            [
                ROBOT_OPT,
                ENV,
                _f("object_name", pa.string()),
                _f("map_version", pa.string()),
                _f("instance_id", pa.int32()),
                _f("link_source", pa.string()),  # 'ground_truth' | 'retrieval' | 'manual'
                _f("confidence", pa.float64(), nullable=True),
                FP,
            ]
        ),
        ("env_id", "map_version"),
        "Which map instance each photographed object is.",
    ),
    TableSpec(
        "models",
        1,
        pa.schema(
            [
                ROBOT_OPT,
                ENV,
                _f("model_version", pa.string()),
                _f("method", pa.string()),
                _f("shots", pa.int32(), nullable=True),
                _f("backbone", pa.string()),
                _f("hyperparams_json", pa.string()),
                _f("seed", pa.int64()),
                _f("input_fingerprints_json", pa.string()),
                _f("code_version", pa.string()),
                _f("curve_json", pa.string()),
                _f("wall_s", pa.float64()),
                _f("weights_path", pa.string()),
                _f("created_ns", pa.int64()),
                FP,
            ]
        ),
        ("env_id", "model_version"),
        "Model registry: one row per trained encoder version.",
    ),
    TableSpec(
        "embeddings",
        1,
        pa.schema(
            [
                ROBOT_OPT,
                ENV,
                _f("model_version", pa.string()),
                _f("map_version", pa.string()),  # the map whose crops were embedded
                _f("item_kind", pa.string()),  # 'crop' | 'photo'
                _f("item_id", pa.string()),
                _f("vector", pa.list_(pa.float32())),
                FP,
            ]
        ),
        ("env_id", "model_version", "map_version"),
        "L2-normalised embeddings of crops and photos, keyed by model version.",
    ),
    TableSpec(
        "photo_framing",
        1,
        pa.schema(
            [
                ROBOT_OPT,
                ENV,
                _f("map_version", pa.string()),  # the map whose crops the photos were judged by
                _f("photo_id", pa.string()),
                _f("close_up", pa.bool_()),  # embedded whole, not by its centre squares
                _f("whole_score", pa.float32()),  # best crop cosine of the whole frame
                _f("centre_score", pa.float32()),  # ... of the centre squares' mean
                FP,
            ]
        ),
        ("env_id", "map_version"),
        "Per photo: whether it is a close-up, judged by the pretrained encoder for every model.",
    ),
    TableSpec(
        "eval_runs",
        1,
        pa.schema(
            [
                ROBOT_OPT,
                ENV,
                _f("run_id", pa.string()),
                _f("method", pa.string()),
                _f("model_version", pa.string(), nullable=True),
                _f("shots", pa.int32(), nullable=True),
                _f("deblur", pa.string()),
                _f("link_source", pa.string()),
                _f("map_version", pa.string()),
                _f("input_fingerprints_json", pa.string()),
                _f("code_version", pa.string()),
                _f("seed", pa.int64()),
                _f("created_ns", pa.int64()),
                FP,
            ]
        ),
        ("env_id", "run_id"),
        "One row per evaluation run: what was evaluated on which data.",
    ),
    TableSpec(
        "eval_ranks",
        1,
        pa.schema(
            [
                ROBOT_OPT,
                ENV,
                _f("run_id", pa.string()),
                _f("query_id", pa.string()),
                _f("object_name", pa.string()),
                _f("true_instance", pa.int32()),
                _f("best_instance", pa.int32()),
                _f("score_true", pa.float64()),
                _f("rank", pa.int32()),
                _f("n_ties", pa.int32()),
                FP,
            ]
        ),
        ("env_id", "run_id"),
        "Per query: rank of the true instance (ties count against it).",
    ),
    TableSpec(
        "eval_results",
        1,
        pa.schema(
            [
                ROBOT_OPT,
                ENV,
                _f("run_id", pa.string()),
                _f("method", pa.string()),
                _f("shots", pa.int32(), nullable=True),
                _f("deblur", pa.string()),
                _f("n_queries", pa.int32()),
                _f("sr", pa.float64()),
                _f("mrr", pa.float64()),
                _f("mr", pa.float64()),
                _f("mean_rank", pa.float64()),
                _f("n_tied_queries", pa.int32()),
                FP,
            ]
        ),
        ("env_id", "run_id"),
        "Per run: SR, MRR, MR (= 1/MRR) and the arithmetic mean rank.",
    ),
    TableSpec(
        "stage_runs",
        1,
        pa.schema(
            [
                _f("robot_id", pa.string(), nullable=True),
                ENV,
                _f("log_id", pa.string(), nullable=True),
                _f("stage", pa.string()),
                _f("partition_json", pa.string()),  # key values of the partitions it wrote
                _f("params_json", pa.string()),
                _f("input_fingerprints_json", pa.string()),
                _f("seed", pa.int64(), nullable=True),
                _f("code_version", pa.string()),
                _f("status", pa.string()),  # 'done' | 'cached' | 'failed'
                _f("started_ns", pa.int64()),
                _f("finished_ns", pa.int64()),
                _f("wall_s", pa.float64()),
                _f("n_rows", pa.int64()),
                _f("detail_json", pa.string()),
                FP,
            ]
        ),
        ("env_id", "stage"),
        "Audit log: every stage execution, cached or computed, with its inputs and wall time.",
        append_only=True,
    ),
]

TABLES: dict[str, TableSpec] = {s.name: s for s in _SPECS}


def get_spec(name: str) -> TableSpec:
    try:
        return TABLES[name]
    except KeyError:
        raise SchemaError(f"unknown table {name!r}; known: {', '.join(TABLES)}") from None


def validate(name: str, table: pa.Table) -> pa.Table:
    """Return ``table`` cast to the declared schema, or raise naming the offending column."""
    spec = get_spec(name)
    want = spec.arrow_schema
    have = set(table.column_names)
    missing = [f.name for f in want if f.name not in have]
    extra = sorted(have - set(want.names))
    if missing or extra:
        raise SchemaError(f"table {name}: missing columns {missing}, unexpected columns {extra}")
    table = table.select(want.names)
    columns = []
    for field in want:
        col = table.column(field.name)
        if not field.nullable and col.null_count:
            raise SchemaError(f"table {name}: column {field.name} has {col.null_count} nulls")
        if col.type != field.type:
            try:
                col = col.cast(field.type)
            except (pa.ArrowInvalid, pa.ArrowNotImplementedError) as exc:
                raise SchemaError(
                    f"table {name}: column {field.name} is {col.type}, expected {field.type}"
                ) from exc
        columns.append(col)
    return pa.Table.from_arrays(columns, schema=want)
