"""Real folders for the viewer's tests, made once per session by the real commands.

Two bundled CommonRoad scenarios (USA_US101-3_3_T-1: 30 instances whose styles differ, so the
runs ask counterfactual queries; ZAM_Tutorial-1_2_T-1: a second country for the filters) are
built, rendered (BEV and FPV), exported (every instance, all in the test split) and evaluated
by two baselines (ctra: command-blind; oracle: the planner's futures), and US101 is driven
closed loop by the planner (the reference) and by ctra for two styles. Every step is the
``stylevla`` command a user runs (click's runner, in this process). Tests that change a
folder copy it first (``copy_folder``).
"""

from __future__ import annotations

import shutil
from dataclasses import dataclass
from pathlib import Path

import pytest
from click.testing import CliRunner

from stylevla.cli import main

SCENARIOS = Path(__file__).parents[2] / "src/stylevla/data/scenarios"
FILES = [SCENARIOS / "USA_US101-3_3_T-1.xml", SCENARIOS / "ZAM_Tutorial-1_2_T-1.xml"]
DRIVE_STYLES = "balanced,sporty"


@dataclass(frozen=True)
class Folders:
    """The session's folders (never changed by a test)."""

    data: Path
    export: Path
    ctra: Path
    oracle: Path
    drive_planner: Path
    drive_ctra: Path


def stylevla(*args: str) -> str:
    """Run one ``stylevla`` command; its output, or the test fails with it."""
    res = CliRunner().invoke(main, [str(a) for a in args], catch_exceptions=False)
    assert res.exit_code == 0, res.output
    return res.output


@pytest.fixture(scope="session")
def view_folders(tmp_path_factory) -> Folders:
    root = tmp_path_factory.mktemp("view")
    f = Folders(
        root / "data",
        root / "export_bev",
        root / "runs" / "ctra",
        root / "runs" / "oracle",
        root / "drive" / "planner",
        root / "drive" / "ctra",
    )
    stylevla("build", *FILES, "--out", f.data, "--workers", "0")
    stylevla("render", f.data, "--views", "bev,fpv", "--workers", "0")
    stylevla("export", f.data, "--out", f.export, "--view", "bev", "--ratios", "0,0,1", "--all")
    for name, out in (("ctra", f.ctra), ("oracle", f.oracle)):
        stylevla("eval", f.export, "--split", "test", "--model", f"baseline:{name}", "--out", out)
    drive = ("--styles", DRIVE_STYLES, "--max-seconds", "3", "--workers", "0")
    stylevla("drive", FILES[0], "--model", "planner:commanded", "--out", f.drive_planner, *drive)
    stylevla(
        "drive", FILES[0], "--model", "baseline:ctra", "--out", f.drive_ctra,
        "--reference", f.drive_planner, *drive,
    )  # fmt: skip
    return f


def copy_folder(src: Path, dst: Path) -> Path:
    """A copy of a session folder a test may change."""
    shutil.copytree(src, dst)
    return dst
