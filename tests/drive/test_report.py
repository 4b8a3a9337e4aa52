"""``stylevla report`` with drive runs beside evaluation runs, and a DRIVE_DIR's own report."""

from __future__ import annotations

import json

from click.testing import CliRunner

from stylevla.cli import main
from stylevla.drive.loop import DriveConfig
from stylevla.drive.run import drive
from stylevla.eval.evaluate import evaluate_run
from stylevla.eval.run import run_predictions
from stylevla.eval.runners import make_runner
from stylevla.export.llava import export_dataset

from ..export.conftest import build_export_data


def test_report_puts_closed_loop_runs_beside_their_open_loop_rows(straight_road, tmp_path):
    road = straight_road("road.xml", with_obstacle=False)
    config = DriveConfig(max_seconds=3.0)
    drives = []
    for model in ("baseline:ctra", "planner:commanded"):
        out = tmp_path / model.replace(":", "-")
        drive([str(road)], model, out, config, styles=("comfort", "sporty"), workers=0)
        drives.append(out)
    ctra = json.loads((drives[0] / "metrics.json").read_text())
    assert set(ctra["per_style"]) == {"comfort", "sporty"}
    assert (drives[0] / "animations" / "ZAM_Test-1_1_T-1__200__comfort.gif").stat().st_size > 0
    own = (drives[0] / "report.md").read_text()
    assert "# Closed loop: baseline:ctra" in own and "Style order" in own
    planner = json.loads((drives[1] / "metrics.json").read_text())
    order = planner["style_order"]
    assert order["pooled"] is None or order["pooled"]["rate"] in (1.0, None)

    build_export_data(tmp_path / "data", n_scenarios=2, steps=1)
    export_dataset(tmp_path / "data", tmp_path / "export", include_all=True, ratios=(0.5, 0, 0.5))
    run = tmp_path / "eval-ctra"
    run_predictions(tmp_path / "export", "test", make_runner("baseline:ctra"), run)
    open_loop = evaluate_run(run, figures=False)["overall"]["score"]

    report = tmp_path / "report"
    result = CliRunner().invoke(main, ["report", str(run), *map(str, drives), "--out", str(report)])
    assert result.exit_code == 0, result.output
    text = (report / "report.md").read_text()
    assert text.index("# Comparison of runs") < text.index("## Closed loop")
    assert "| baseline:ctra |" in text  # the open-loop row
    closed = json.loads((report / "closed_loop.json").read_text())["runs"]
    rows = {(r["run"].split(" ")[0], r["style"]): r for r in closed}
    assert rows[("baseline:ctra", "all")]["open_loop_score"] == open_loop
    assert rows[("planner:commanded", "all")]["open_loop_score"] is None
    assert rows[("baseline:ctra", "comfort")]["episodes"] == 1
    assert (report / "closed_loop.csv").read_text().startswith("run,")
    # drive runs alone make a report folder too
    alone = CliRunner().invoke(main, ["report", *map(str, drives), "--out", str(tmp_path / "r2")])
    assert alone.exit_code == 0, alone.output
    assert "(no evaluation run given" in (tmp_path / "r2" / "report.md").read_text()
