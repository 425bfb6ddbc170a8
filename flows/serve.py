"""Serve the nightly and retrain deployments from this process (``flow.serve``-style)."""

from __future__ import annotations

import argparse
from pathlib import Path

from flows.prefect_env import configure_prefect, warehouse_root


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--warehouse", default=None)
    parser.add_argument("--logs", type=Path, required=True)
    parser.add_argument("--nightly-cron", default="0 2 * * *")
    parser.add_argument("--retrain-every-s", type=int, default=900)
    args = parser.parse_args()
    root = warehouse_root(args.warehouse)
    configure_prefect(root)
    from prefect import serve
    from prefect.deployments.runner import RunnerDeployment

    from flows.nightly import nightly_flow
    from flows.retrain import retrain_flow

    deployments = [
        nightly_flow.to_deployment(
            name="nightly",
            cron=args.nightly_cron,
            parameters={"warehouse": str(root), "logs_dir": str(args.logs)},
        ),
        retrain_flow.to_deployment(
            name="retrain-on-new-photos",
            interval=args.retrain_every_s,
            parameters={"warehouse": str(root)},
        ),
    ]
    serve(*[d for d in deployments if isinstance(d, RunnerDeployment)])


if __name__ == "__main__":
    main()
