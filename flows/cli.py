"""The ``bridgenav`` command: one subcommand per flow.

Prefect is imported only inside commands, after the warehouse is known, so that its state lives
in ``<warehouse>/.prefect`` and nothing touches the network.
"""

from __future__ import annotations

import json
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any

import typer

from flows.prefect_env import configure_prefect
from flows.prefect_server import start_early, wait_ready
from tasks.torch_runtime import tune_malloc
from tasks.warehouse.fingerprint import use_hash_memo
from tasks.warehouse.location import WarehouseRoot, open_warehouse, state_dir

app = typer.Typer(
    name="bridgenav",
    help="Find the object a person photographed in a robot's exploration logs.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=False,
)
bench_app = typer.Typer(help="Benchmarks that print JSON.", no_args_is_help=True)
photos_app = typer.Typer(help="Register user photos of objects to find.", no_args_is_help=True)
app.add_typer(bench_app, name="bench")
app.add_typer(photos_app, name="photos")


#: File hashes of logs and photo folders already read, in the state folder (see HashMemo).
HASH_MEMO = "file-hashes.json"


class _State:
    warehouse: WarehouseRoot = open_warehouse()
    verbose: bool = False
    wait: bool = True


WarehouseOpt = Annotated[
    str | None,
    typer.Option(
        "--warehouse",
        help="Warehouse root: a folder or an fsspec URL such as s3://bucket/prefix "
        "(default: $BRIDGENAV_WAREHOUSE or ./warehouse).",
    ),
]
StateDirOpt = Annotated[
    Path | None,
    typer.Option(
        "--state-dir",
        help="Machine-local state (Prefect, writer lock, DuckDB catalog) of a URL warehouse "
        "(default: $BRIDGENAV_STATE or ~/.cache/bridgenav/<hash>); a local warehouse keeps "
        "its own.",
    ),
]


@app.callback()
def _main(
    warehouse: WarehouseOpt = None,
    state: StateDirOpt = None,
    verbose: Annotated[bool, typer.Option("--verbose", "-v", help="Show Prefect's logs.")] = False,
    wait: Annotated[
        bool, typer.Option(help="Wait while another run writes to the warehouse (else refuse).")
    ] = True,
) -> None:
    _State.warehouse = open_warehouse(warehouse, state)
    _State.verbose = verbose
    _State.wait = wait


def _prefect(write: bool = True) -> WarehouseRoot:
    """Configure Prefect for this warehouse (call before importing any flow module) and, for
    commands that write, wait until no other bridgenav process writes to it.  Both live in the
    warehouse's state folder: the warehouse itself, or ``--state-dir`` for a URL."""
    local = state_dir(_State.warehouse)
    configure_prefect(local, _State.verbose)
    use_hash_memo(local / HASH_MEMO)
    if write:
        from tasks.warehouse.lock import acquire_writer_lock

        acquire_writer_lock(local, wait=_State.wait)
    start_early()
    return _State.warehouse


def _print_json(obj: Any) -> None:
    typer.echo(json.dumps(obj, indent=2, sort_keys=True, default=str))


@app.command()
def world(
    out: Annotated[Path, typer.Option("--out", help="Folder to write the world into.")],
    seed: Annotated[int, typer.Option(help="Random seed; same seed, same bytes.")] = 0,
    small: Annotated[
        bool, typer.Option("--small", help="Few frames and objects, for tests.")
    ] = False,
    assets: Annotated[
        Path | None, typer.Option(help="Folder of real scanned meshes to place among objects.")
    ] = None,
    fmt: Annotated[
        list[str] | None, typer.Option("--format", help="ros1, ros2 or mcap (repeatable).")
    ] = None,
    odometry: Annotated[bool, typer.Option(help="Write wheel odometry and TF.")] = True,
    lidar: Annotated[bool, typer.Option(help="Write 3D LiDAR scans.")] = True,
) -> None:
    """Generate the demo world: a home as a robot log, phone photos and ground truth."""
    _prefect(write=False)
    from flows.world import world_flow

    wait_ready()
    summary = world_flow(
        out_dir=out,
        seed=seed,
        small=small,
        assets=assets,
        formats=tuple(fmt or ["ros1"]),
        odometry=odometry,
        lidar=lidar,
    )
    _print_json({
        "out_dir": summary.out_dir, "seed": summary.seed, "small": summary.small,
        "objects": summary.n_objects, "targets": summary.targets, "frames": summary.n_frames,
        "lidar_scans": summary.n_scans, "odometry": summary.n_odom,
        "train_photos": summary.n_train_photos, "query_photos": summary.n_query_photos,
        "logs": summary.logs, "topics": summary.topics, "elapsed_s": round(summary.elapsed_s, 1),
    })


@app.command()
def ingest(
    logs: Annotated[
        list[Path], typer.Argument(help="ROS1 .bag, ROS2 .db3/.mcap, or frame folders.")
    ],
    robot_id: Annotated[str | None, typer.Option(help="Robot that recorded the logs.")] = None,
    env_id: Annotated[str | None, typer.Option(help="Environment (home) the logs are of.")] = None,
    manifest: Annotated[
        Path | None, typer.Option(help="CSV with columns path,robot_id,env_id[,log_id].")
    ] = None,
    rgb_topic: Annotated[str | None, typer.Option(help="RGB image topic.")] = None,
    depth_topic: Annotated[str | None, typer.Option(help="Depth image topic.")] = None,
    camera_info_topic: Annotated[str | None, typer.Option(help="CameraInfo topic.")] = None,
    odom_topic: Annotated[str | None, typer.Option(help="Odometry topic.")] = None,
    lidar_topic: Annotated[str | None, typer.Option(help="PointCloud2 topic.")] = None,
    world_frame: Annotated[str | None, typer.Option(help="TF frame used as the world.")] = None,
    max_frames: Annotated[int | None, typer.Option(help="Read at most this many frames.")] = None,
    pose_method: Annotated[
        str, typer.Option(help="auto, odometry, kiss_icp_lidar, kiss_icp_depth, rgbd_odometry.")
    ] = "auto",
    force: Annotated[bool, typer.Option(help="Recompute even when cached.")] = False,
) -> None:
    """Read logs into the frames table and estimate a camera pose for every frame."""
    root = _prefect()
    from flows.ingest import ingest_flow
    from tasks.logs.manifest import resolve_logs

    entries = resolve_logs(logs, manifest, robot_id, env_id)
    options = {
        "rgb_topic": rgb_topic,
        "depth_topic": depth_topic,
        "camera_info_topic": camera_info_topic,
        "odom_topic": odom_topic,
        "lidar_topic": lidar_topic,
        "world_frame": world_frame,
        "max_frames": max_frames,
    }
    wait_ready()
    summary = ingest_flow(
        warehouse=root,
        logs=entries,
        options={k: v for k, v in options.items() if v is not None},
        pose_method=pose_method,
        force=force,
    )
    _print_json(summary)


def _set_value(raw: str) -> Any:
    """A `--set` value: JSON where it parses (numbers, booleans, lists), else the text itself."""
    try:
        return json.loads(raw)
    except json.JSONDecodeError:
        return raw


def _parse_sets(values: list[str] | None) -> dict[str, dict[str, Any]]:
    """``--set segment.min_segment_area_px=200`` -> {"segment": {"min_segment_area_px": 200}}."""
    out: dict[str, dict[str, Any]] = {"poses": {}, "segment": {}, "map": {}, "crops": {}}
    for item in values or []:
        key, sep, raw = item.partition("=")
        stage, dot, name = key.partition(".")
        if not sep or not dot or stage not in out:
            raise typer.BadParameter(
                f"{item!r}: expected STAGE.PARAM=VALUE with STAGE one of {', '.join(out)}"
            )
        out[stage][name] = _set_value(raw)
    return out


#: Training settings that have options of their own on `train`.
_TRAIN_OWN_OPTIONS = ("method", "shots", "seed")


def _parse_train_sets(values: list[str] | None) -> dict[str, Any]:
    """``--set lr=0.05 --set augment.blur_p=0.3`` -> {"lr": 0.05, "augment": {"blur_p": 0.3}},
    checked against TrainConfig here, so a misspelt name fails before any data is read."""
    from pydantic import ValidationError

    from tasks.train.config import TrainConfig

    out: dict[str, Any] = {}
    for item in values or []:
        key, sep, raw = item.partition("=")
        if not sep or not key:
            raise typer.BadParameter(f"{item!r}: expected NAME=VALUE (a TrainConfig field)")
        if key in _TRAIN_OWN_OPTIONS:
            raise typer.BadParameter(f"{item!r}: {key} has its own option, --{key}")
        value = _set_value(raw)
        group, dot, name = key.partition(".")
        if dot:
            out.setdefault(group, {})[name] = value
        else:
            out[key] = value
    try:
        TrainConfig(**out)
    except ValidationError as err:
        problems = "; ".join(
            f"{'.'.join(str(p) for p in e['loc'])}: {e['msg']}" for e in err.errors()
        )
        raise typer.BadParameter(f"--set {' '.join(values or [])}: {problems}") from err
    return out


ForceOpt = Annotated[
    str | None, typer.Option(help="Recompute this stage and every later one.")
]
RunnerOpt = Annotated[
    str,
    typer.Option(
        "--runner", help="Task runner of the per-log stages: thread (one at a time) or dask."
    ),
]
DaskAddressOpt = Annotated[
    str | None,
    typer.Option(help="Dask scheduler, e.g. tcp://host:8786 (default: start a local cluster)."),
]
DaskWorkersOpt = Annotated[int, typer.Option(help="Worker processes of a local Dask cluster.")]
SegmentChunksOpt = Annotated[
    int, typer.Option(help="Segment each log's frames in this many parallel tasks.")
]


def _runner_spec(runner: str, dask_address: str | None, dask_workers: int) -> Any:
    """The RunnerSpec of the --runner options (flows.runners imports Prefect)."""
    from flows.runners import RunnerSpec

    if runner not in ("thread", "dask"):
        raise typer.BadParameter(f"--runner {runner!r}: expected thread or dask")
    if dask_address and runner != "dask":
        raise typer.BadParameter("--dask-address needs --runner dask")
    return RunnerSpec.model_validate(
        {"kind": runner, "address": dask_address, "workers": dask_workers}
    )


def _pipeline_command(until: str | None) -> Callable[..., None]:
    """The `run` command, or with ``until`` the command that runs the pipeline up to that stage
    (the earlier stages only where their outputs are not current)."""

    def command(
        logs: Annotated[
            list[Path], typer.Argument(help="ROS1 .bag, ROS2 .db3/.mcap, or frame folders.")
        ],
        robot_id: Annotated[str | None, typer.Option(help="Robot that recorded the logs.")] = None,
        env_id: Annotated[
            str | None, typer.Option(help="Environment (home) the logs are of.")
        ] = None,
        manifest: Annotated[
            Path | None, typer.Option(help="CSV with columns path,robot_id,env_id[,log_id].")
        ] = None,
        deblur: Annotated[
            str, typer.Option(help="none, classical or learned.")
        ] = "none" if until != "deblur" else "classical",
        pose_method: Annotated[
            str,
            typer.Option(help="auto, odometry, kiss_icp_lidar, kiss_icp_depth, rgbd_odometry."),
        ] = "auto",
        set_: Annotated[
            list[str] | None,
            typer.Option(
                "--set",
                help="Stage parameter, e.g. segment.min_segment_area_px=200 "
                "(stages: poses, segment, map, crops; repeatable).",
            ),
        ] = None,
        force: ForceOpt = None,
        max_frames: Annotated[
            int | None, typer.Option(help="Read at most this many frames.")
        ] = None,
        seed: Annotated[int, typer.Option(help="Seed of the learned deblur network.")] = 0,
        runner: RunnerOpt = "thread",
        dask_address: DaskAddressOpt = None,
        dask_workers: DaskWorkersOpt = 2,
        segment_chunks: SegmentChunksOpt = 1,
    ) -> None:
        sets = _parse_sets(set_)
        from flows.run import check_until

        try:
            check_until(until, deblur)
        except ValueError as err:
            raise typer.BadParameter(str(err)) from err
        root = _prefect()
        from flows.run import run_flow
        from flows.runners import call_with_runner
        from tasks.logs.manifest import resolve_logs

        wait_ready()
        summary = call_with_runner(
            run_flow if until is None else run_flow.with_options(name=until),
            _runner_spec(runner, dask_address, dask_workers),
            warehouse=root,
            logs=resolve_logs(logs, manifest, robot_id, env_id),
            options={"max_frames": max_frames} if max_frames else {},
            pose_method=pose_method,
            deblur=deblur,
            pose_params=sets["poses"],
            segment_params=sets["segment"],
            map_params=sets["map"],
            crop_params=sets["crops"],
            force_from=force,
            seed=seed,
            segment_chunks=segment_chunks,
            until=until,
        )
        _print_json(summary)

    return command


_STEP_HELP = {
    None: "Take logs from raw to crops: ingest, poses, deblur, segment, map, crops.",
    "deblur": "Run the pipeline up to deblur (classical or learned) and stop; earlier stages "
    "run only where their outputs are not current.",
    "segment": "Run the pipeline up to segmentation and stop; earlier stages run only where "
    "their outputs are not current.",
    "map": "Run the pipeline up to each environment's instance voxel map and stop; earlier "
    "stages run only where their outputs are not current.",
    "crops": "Run the pipeline up to the crops table, its last stage: the same as `run`.",
}
for _until, _help in _STEP_HELP.items():
    app.command(_until or "run", help=_help)(_pipeline_command(_until))


EnvOpt = Annotated[str | None, typer.Option(help="Environment (home); default home0.")]
DeblurOpt = Annotated[str, typer.Option(help="Which crops: none, classical or learned deblur.")]


def _env(env_id: str | None) -> str:
    from tasks.logs.manifest import DEFAULT_ENV

    return env_id or DEFAULT_ENV


@app.command()
def nightly(
    logs: Annotated[
        Path,
        typer.Option(
            "--logs", help="Folder of robot logs (manifest.csv inside names robot/env ids)."
        ),
    ],
    photos: Annotated[
        Path | None, typer.Option(help="Photo folder to register first (train/, query/).")
    ] = None,
    ground_truth: Annotated[
        Path | None, typer.Option(help="Demo-world folder: link photos by its ground truth.")
    ] = None,
    links: Annotated[
        Path | None, typer.Option(help="CSV object_name,instance_id of manual links.")
    ] = None,
    robot_id: Annotated[str | None, typer.Option(help="Robot of logs the manifest omits.")] = None,
    env_id: EnvOpt = None,
    train_method: Annotated[
        list[str] | None, typer.Option(help="Methods to (re)train (repeatable).")
    ] = None,
    deblur: DeblurOpt = "none",
    force: ForceOpt = None,
    seed: Annotated[int, typer.Option(help="Random seed.")] = 0,
    runner: RunnerOpt = "thread",
    dask_address: DaskAddressOpt = None,
    dask_workers: DaskWorkersOpt = 2,
    segment_chunks: SegmentChunksOpt = 1,
) -> None:
    """Rebuild maps, encoders, embeddings and evaluations for every log; cached stages skip."""
    root = _prefect()
    from flows.nightly import nightly_flow

    methods = tuple(train_method or ["crossia"])
    wait_ready()
    summary = nightly_flow(
        warehouse=root,
        logs_dir=logs,
        photos_dir=photos,
        ground_truth=ground_truth,
        links_csv=links,
        robot_id=robot_id,
        env_id=env_id,
        train_methods=methods,
        evaluate_methods=("sift", "pretrained", *methods),
        deblur=deblur,
        force_from=force,
        seed=seed,
        runner=_runner_spec(runner, dask_address, dask_workers),
        segment_chunks=segment_chunks,
    )
    _print_json(summary)


@app.command()
def demo(
    seed: Annotated[int, typer.Option(help="World and training seed.")] = 0,
    small: Annotated[bool, typer.Option("--small", help="The small world (a quick look).")] = False,
    assets: Annotated[
        Path | None, typer.Option(help="Folder of real scanned meshes to add to the world.")
    ] = None,
) -> None:
    """Build the demo world and run the whole pipeline on it; print the results table."""
    root = _prefect()
    from flows.demo import demo_flow

    wait_ready()
    result = demo_flow(warehouse=root, seed=seed, small=small, assets=assets)
    report = result["report"]["path"] if result["report"] else "none"
    typer.echo(f"world: {result['world']['world']}  report: {report}")
    typer.echo(result["table"])


@app.command()
def locate(
    photo: Annotated[Path, typer.Argument(help="Query photo of the object to find.")],
    model: Annotated[
        str | None, typer.Option("--model", help="Model version (default: newest CrossIA).")
    ] = None,
    env_id: EnvOpt = None,
    deblur: DeblurOpt = "none",
    top_k: Annotated[int, typer.Option(help="How many instances to list.")] = 5,
) -> None:
    """Turn a query photo into a navigation goal, or answer "not in the map"."""
    root = _prefect(write=False)
    from flows.learn import locate_flow

    wait_ready()
    _print_json(
        locate_flow(
            warehouse=root,
            env_id=_env(env_id),
            photo=photo,
            model_version=model,
            deblur=deblur,
            top_k=top_k,
        )
    )


@app.command()
def benchmark(
    seed: Annotated[int, typer.Option(help="World and training seed.")] = 0,
    small: Annotated[bool, typer.Option("--small", help="The small world (a quick look).")] = False,
    deblur: Annotated[str, typer.Option(help="Deblur of the 'with deblur' rows.")] = "classical",
) -> None:
    """Reproduce the paper's Tables I and II on the demo world; write table, plots, report."""
    root = _prefect()
    from flows.benchmark import benchmark_flow

    wait_ready()
    result = benchmark_flow(warehouse=root, seed=seed, small=small, deblur_method=deblur)
    typer.echo(f"table: {result['markdown']}  report: {result['report']}")
    typer.echo(result["table"])


@photos_app.command("add")
def photos_add(
    folder: Annotated[
        Path, typer.Argument(help="Folder with train/<object>/ and query/<object>/.")
    ],
    env_id: EnvOpt = None,
) -> None:
    """Register user photos (EXIF-rotated, RGB, content-hashed, originals kept)."""
    root = _prefect()
    from flows.learn import photos_flow

    wait_ready()
    _print_json(photos_flow(warehouse=root, env_id=_env(env_id), folder=folder))


@app.command("import-crops")
def import_crops(
    folder: Annotated[
        Path, typer.Argument(help="DIR with robot/<instance>/, photos/train/, photos/query/.")
    ],
    env_id: EnvOpt = None,
    force: Annotated[bool, typer.Option(help="Re-import even when unchanged.")] = False,
) -> None:
    """Import an external crop dataset as an environment's map, crops, photos and links."""
    root = _prefect()
    from flows.learn import import_crops_flow

    wait_ready()
    _print_json(import_crops_flow(warehouse=root, env_id=_env(env_id), folder=folder, force=force))


@app.command()
def train(
    method: Annotated[str, typer.Option(help="simview, crossia or crossia_dann.")] = "crossia",
    shots: Annotated[
        int | None, typer.Option(help="Training photos per object (default: all).")
    ] = None,
    env_id: EnvOpt = None,
    deblur: DeblurOpt = "none",
    epochs: Annotated[int | None, typer.Option(help="Training epochs.")] = None,
    input_size: Annotated[int | None, typer.Option(help="Train-time input side, px.")] = None,
    seed: Annotated[int, typer.Option(help="Random seed (recorded with the model).")] = 0,
    nproc: Annotated[
        int | None,
        typer.Option(
            min=1,
            help="Training processes under torchrun (CPU: gloo); default one per GPU when "
            "there are several, else 1.",
        ),
    ] = None,
    set_: Annotated[
        list[str] | None,
        typer.Option(
            "--set",
            help="Training setting, e.g. lr=0.05 or augment.blur_p=0.3 (any TrainConfig field "
            "but method, shots and seed; repeatable; recorded with the model).",
        ),
    ] = None,
) -> None:
    """Fine-tune an image encoder so robot crops match phone photos; register the model."""
    overrides = _parse_train_sets(set_)
    root = _prefect()
    from flows.learn import train_flow

    overrides.update(
        {k: v for k, v in {"epochs": epochs, "input_size": input_size}.items() if v is not None}
    )
    wait_ready()
    _print_json(
        train_flow(
            warehouse=root,
            env_id=_env(env_id),
            method=method,
            shots=shots,
            deblur=deblur,
            overrides=overrides,
            seed=seed,
            nproc=nproc,
        )
    )


@app.command()
def embed(
    model: Annotated[str, typer.Option("--model", help="Model version, or 'pretrained'.")],
    env_id: EnvOpt = None,
    deblur: DeblurOpt = "none",
) -> None:
    """Embed the environment's crops and photos with a model version."""
    root = _prefect()
    from flows.learn import embed_flow

    wait_ready()
    _print_json(embed_flow(warehouse=root, env_id=_env(env_id), model_version=model, deblur=deblur))


@app.command()
def evaluate(
    env_id: EnvOpt = None,
    deblur: DeblurOpt = "none",
    sift_keypoints: Annotated[int, typer.Option(help="Keypoints per query photo.")] = 300,
) -> None:
    """SR/MRR/MR of SIFT matching, the pretrained encoder and the newest trained models."""
    root = _prefect()
    from flows.learn import evaluate_flow

    wait_ready()
    _print_json(
        evaluate_flow(
            warehouse=root, env_id=_env(env_id), deblur=deblur, sift_keypoints=sift_keypoints
        )
    )


@bench_app.command("ingest")
def bench_ingest(
    data: Annotated[
        Path | None, typer.Option(help="Shared data folder (default: $BRIDGENAV_DATA).")
    ] = None,
    frames: Annotated[int, typer.Option(help="7-Scenes frames per log kind.")] = 300,
) -> None:
    """Ingest frames/s for each log kind, and pose accuracy/speed per estimator."""
    from tasks.bench_ingest import run_bench_ingest

    _print_json(run_bench_ingest(_data_root(data), frames))


@bench_app.command("map")
def bench_map(
    data: Annotated[
        Path | None, typer.Option(help="Shared data folder (default: $BRIDGENAV_DATA).")
    ] = None,
    frames: Annotated[int, typer.Option(help="7-Scenes frames for the speed run.")] = 600,
    deblur: Annotated[
        list[str] | None, typer.Option(help="Deblur options to time (repeatable).")
    ] = None,
    world: Annotated[
        Path | None, typer.Option(help="Demo-world folder (default: generate seed 0).")
    ] = None,
    set_: Annotated[
        list[str] | None,
        typer.Option(
            "--set", help="Stage parameter, as for `run` (segment.min_segment_area_px=100)."
        ),
    ] = None,
) -> None:
    """Map/crop quality on the demo world and pipeline frames/s on 7-Scenes."""
    from tasks.bench_map import run_bench_map

    params = _parse_sets(set_)
    _print_json(
        run_bench_map(
            _data_root(data),
            frames,
            tuple(deblur or ["none", "classical", "learned"]),
            world,
            params,
        )
    )


@bench_app.command("eval")
def bench_eval(
    queries: Annotated[int, typer.Option(help="Query photos.")] = 640,
    crops: Annotated[int, typer.Option(help="Crops.")] = 2000,
) -> None:
    """Ranking + metrics: the product's SQL path vs pure numpy, same numbers, as a ratio."""
    from tasks.evaluate.bench import bench_eval as run

    _print_json(run(n_queries=queries, n_crops=crops))


@app.command()
def status() -> None:
    """List stages per log with their latest run and whether their cache is current."""
    from tasks.warehouse.status import stage_status

    rows = stage_status(_State.warehouse)
    if not rows:
        typer.echo(f"no stage has run in {_State.warehouse} yet")
        return
    for r in rows:
        typer.echo(
            f"{r['env_id']:<12} {r['log_id'] or '-':<24} {r['stage']:<10} {r['status']:<7} "
            f"{r['cache']:<8} {r['fingerprint'][:12]}  {r['finished']}  {r['wall_s']:.2f}s"
        )


@app.command()
def sql(
    query: Annotated[str, typer.Argument(help="SQL over the table views (read-only).")],
) -> None:
    """Run a query on the warehouse's DuckDB views (also for a URL warehouse) and print it."""
    from tasks.warehouse.catalog import connect

    con = connect(_State.warehouse)
    try:
        result = con.sql(query)
        if result is not None:
            typer.echo(str(result))
    finally:
        con.close()


def _data_root(explicit: Path | None) -> Path:
    if explicit is not None:
        return explicit
    env = os.environ.get("BRIDGENAV_DATA")
    if env:
        return Path(env)
    return Path(__file__).resolve().parents[1].parent / "shared" / "data"


def main() -> None:
    tune_malloc()
    try:
        app()
    except KeyboardInterrupt:
        sys.exit(130)
    except (ValueError, FileNotFoundError, RuntimeError) as exc:
        # Input problems (bad logs, photos, manifests) carry a message naming the culprit.
        typer.echo(f"bridgenav: error: {exc}", err=True)
        sys.exit(1)
