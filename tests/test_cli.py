"""The command line contract: every subcommand has --help; unfinished ones refuse honestly."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from flows.cli import app

SUBCOMMANDS = [
    "world",
    "ingest",
    "run",
    "deblur",
    "segment",
    "map",
    "crops",
    "photos",
    "import-crops",
    "train",
    "embed",
    "evaluate",
    "benchmark",
    "locate",
    "nightly",
    "demo",
    "bench",
    "status",
]

runner = CliRunner()


@pytest.mark.parametrize("name", SUBCOMMANDS)
def test_every_subcommand_has_help(name: str) -> None:
    result = runner.invoke(app, [name, "--help"])
    assert result.exit_code == 0, result.output
    assert "Usage" in result.output


def test_status_on_an_empty_warehouse(tmp_path: Path) -> None:
    result = runner.invoke(app, ["--warehouse", str(tmp_path / "wh"), "status"])
    assert result.exit_code == 0
    assert "no stage has run" in result.output


def test_warehouse_from_environment(tmp_path: Path) -> None:
    wh = tmp_path / "from-env"
    result = runner.invoke(app, ["status"], env={"BRIDGENAV_WAREHOUSE": str(wh)})
    assert result.exit_code == 0
    assert str(wh) in result.output


def test_console_script_is_installed() -> None:
    exe = Path(sys.executable).with_name("bridgenav")
    out = subprocess.run([str(exe), "--help"], capture_output=True, text=True, check=False)
    assert out.returncode == 0 and "ingest" in out.stdout


def test_train_settings_are_parsed_and_checked_before_training() -> None:
    from flows.cli import _parse_train_sets

    assert _parse_train_sets(["lr=0.05", "augment.blur_p=0.3", "photo_scales=[1.0]"]) == {
        "lr": 0.05,
        "augment": {"blur_p": 0.3},
        "photo_scales": [1.0],
    }
    for bad, named in (("lrr=0.1", "lrr"), ("augment.blur_p=2", "augment.blur_p"),
                       ("seed=3", "--seed"), ("lr", "NAME=VALUE")):
        result = runner.invoke(app, ["train", "--set", bad])
        assert result.exit_code != 0, bad
        assert named in result.output, result.output
