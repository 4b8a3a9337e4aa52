"""The command line as a user runs it: build, stats, filter, and clear errors."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest


def _run(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "stylevla", *args], capture_output=True, text=True, check=check
    )


def test_build_stats_and_filter(tmp_path):
    out = tmp_path / "data"
    res = _run(
        "build", "synthetic:2:7", "bundled", "--out", str(out), "--workers", "2", "--samples", "100"
    )
    assert "done: 5 scenarios planned" in res.stdout
    assert "failures: none" in res.stdout and not (out / "failures.jsonl").exists()
    assert (out / "filter.json").exists() and (out / "manifest.json").exists()
    assert len(list((out / "synthetic").glob("*.xml"))) == 2
    stats = _run("stats", str(out)).stdout
    assert "Table II" in stats and "separability" in stats and "default / comfort" in stats
    kept_before = sum(e["kept"] for e in _filter_summary(out))
    res = _run("filter", str(out), "--threshold", "20")
    assert "kept" in res.stdout
    assert json.loads((out / "filter.json").read_text())["threshold"] == 20.0
    assert sum(e["kept"] for e in _filter_summary(out)) >= kept_before
    again = _run(
        "build", "synthetic:2:7", "bundled", "--out", str(out), "--workers", "2", "--samples", "100"
    )
    assert "0 scenarios planned, 5 already complete" in again.stdout


def _filter_summary(out):
    import pyarrow.parquet as pq

    rows = []
    for p in sorted((out / "instances").glob("*.parquet")):
        t = pq.read_table(p, columns=["kept"]).to_pylist()
        rows.append({"kept": sum(bool(r["kept"]) for r in t)})
    return rows


def test_bad_options_give_clear_errors(tmp_path):
    res = _run("build", "bundled", "--out", str(tmp_path / "d"), "--styles", "fast", check=False)
    assert res.returncode == 2 and "unknown style" in res.stderr
    res = _run("build", "synthetic:x", "--out", str(tmp_path / "d2"), "--workers", "0", check=False)
    assert res.returncode == 2 and "synthetic:N[:SEED]" in res.stderr
    res = _run("stats", str(tmp_path / "missing"), check=False)
    assert res.returncode == 2


def test_render_export_eval_report(tmp_path):
    """The user's path from a dataset to a side-by-side report, through the CLI."""
    data, export = tmp_path / "data", tmp_path / "export"
    _run(
        "build", "bundled", "--out", str(data), "--workers", "0", "--samples", "100", "--limit", "1"
    )
    assert "rendered" in _run("render", str(data), "--views", "bev", "--workers", "0").stdout
    _run("export", str(data), "--out", str(export), "--view", "bev", "--all")
    runs = []
    for model in ("ground-truth", "ctra"):
        run = tmp_path / model
        res = _run(
            "eval",
            str(export),
            "--split",
            "train",
            "--model",
            f"baseline:{model}",
            "--out",
            str(run),
        )
        assert (
            "Score" in res.stdout
            and (run / "metrics.json").exists()
            and (run / "report.md").exists()
        )
        runs.append(str(run))
    metrics = json.loads((tmp_path / "ground-truth" / "metrics.json").read_text())
    assert metrics["overall"]["psr_all"] == 1.0 and metrics["overall"]["score"] > 0.9
    _run("report", *runs, "--out", str(tmp_path / "report"))
    table = (tmp_path / "report" / "report.md").read_text()
    assert "baseline:ground-truth" in table and "baseline:ctra" in table
    assert (tmp_path / "report" / "comparison.csv").exists()
    res = _run(
        "eval", str(export), "--model", "nonsense:x", "--out", str(tmp_path / "bad"), check=False
    )
    assert res.returncode == 2 and "error" in res.stderr.lower()


# --------------------------------------------------------------------------- wrong paths
@pytest.fixture(scope="module")
def folders(tmp_path_factory) -> dict[str, Path]:
    """One real folder of each kind (dataset, export, evaluation run) and the wrong things a
    user may pass instead (a missing path, a file, an empty folder, a path below a file)."""
    from stylevla.eval.evaluate import evaluate_run
    from stylevla.eval.run import run_predictions
    from stylevla.eval.runners import make_runner
    from stylevla.export.llava import export_dataset

    from .export.conftest import build_export_data

    root = tmp_path_factory.mktemp("cli_paths")
    build_export_data(root / "data", n_scenarios=2, steps=1)
    export_dataset(root / "data", root / "export", include_all=True, ratios=(0.5, 0, 0.5))
    run_predictions(root / "export", "test", make_runner("baseline:ctra"), root / "run")
    evaluate_run(root / "run", figures=False)
    (root / "afile.txt").write_text("not what any command needs\n")
    (root / "empty").mkdir()
    return {
        "root": root,
        "dataset": root / "data",
        "export": root / "export",
        "run": root / "run",
        "missing": root / "missing",
        "file": root / "afile.txt",
        "empty": root / "empty",
        "below_file": root / "afile.txt" / "sub",
    }


_CFG = str(Path(__file__).parents[1] / "configs/train/compact_bev.yaml")
_URL = "http://127.0.0.1:9/v1"
#: command -> (argv with {P} for the path under test, the wrong things to pass as {P}).
_IN = ("missing", "file", "empty")
#: The rest of a one-scenario build in this process.
_BUILD0 = ("--out", "{OUT}", "--workers", "0", "--limit", "1")
COMMANDS: dict[str, tuple[list[str], tuple[str, ...]]] = {
    "stats": (["stats", "{P}"], (*_IN, "export", "run")),
    "filter": (["filter", "{P}"], (*_IN, "export", "run")),
    "render": (["render", "{P}", "--views", "bev", "--workers", "0"], (*_IN, "export", "run")),
    "review": (["review", "{P}", "--scenario", "x"], (*_IN, "export", "run")),
    "export": (["export", "{P}", "--out", "{OUT}"], (*_IN, "export", "run")),
    "export --out": (["export", "{dataset}", "--out", "{P}"], ("file", "below_file", "run")),
    "export --template": (
        ["export", "{dataset}", "--out", "{OUT}", "--template", "{P}"],
        ("missing", "empty"),
    ),
    "eval": (
        ["eval", "{P}", "--model", "baseline:ctra", "--out", "{OUT}"],
        (*_IN, "dataset", "run"),
    ),
    "eval --out": (
        ["eval", "{export}", "--model", "baseline:ctra", "--out", "{P}"],
        ("file", "below_file", "dataset", "export"),
    ),
    "eval --style-filters": (
        [
            "eval",
            "{export}",
            "--model",
            "baseline:ctra",
            "--out",
            "{OUT}",
            "--style-filters",
            "{P}",
        ],
        ("missing", "file", "empty"),
    ),
    "eval --model compact:": (
        ["eval", "{export}", "--model", "compact:{P}", "--out", "{OUT}"],
        (*_IN, "dataset", "export"),
    ),
    "eval --model hf:": (
        ["eval", "{export}", "--model", "hf:{P}", "--out", "{OUT}"],
        ("missing", "file", "empty", "dataset"),
    ),
    "report": (["report", "{P}", "--out", "{OUT}"], (*_IN, "dataset", "export")),
    "report --out": (["report", "{run}", "--out", "{P}"], ("file", "dataset", "export", "run")),
    "serve": (
        ["serve", "--model", "baseline:ground-truth", "--export-dir", "{P}", "--port", "9"],
        (*_IN, "dataset", "run"),
    ),
    "train": (
        ["train", "--config", _CFG, "export_dir={P}", "out_dir={OUT}"],
        (*_IN, "dataset", "run"),
    ),
    "train --config": (["train", "--config", "{P}"], ("missing", "empty")),
    "train out_dir": (
        ["train", "--config", _CFG, "export_dir={export}", "out_dir={P}"],
        ("file", "below_file", "dataset", "export", "run"),
    ),
    "ablate": (
        ["ablate", "--config", _CFG, "--variants", "reg", "export_dir={P}", "out_dir={OUT}"],
        (*_IN, "dataset", "run"),
    ),
    "ablate --out": (
        ["ablate", "--config", _CFG, "--variants", "reg", "--out", "{P}", "export_dir={export}"],
        ("file", "dataset", "export", "run"),
    ),
    "merge": (["merge", "{P}", "--out", "{OUT}"], (*_IN, "dataset", "export", "run")),
    "prompt optimize": (
        ["prompt", "optimize", "{P}", "--model", "m", "--base-url", _URL, "--out", "{OUT}"],
        (*_IN, "dataset", "run"),
    ),
    "prompt optimize --out": (
        ["prompt", "optimize", "{export}", "--model", "m", "--base-url", _URL, "--out", "{P}"],
        ("empty", "below_file"),
    ),
    "build --out": (
        ["build", "bundled", "--out", "{P}", "--workers", "0", "--limit", "1"],
        ("file", "below_file", "export", "run"),
    ),
    "build --recovery-driver compact:": (
        ["build", "bundled", "--recovery", "1", "--recovery-driver", "compact:{P}", *_BUILD0],
        (*_IN, "dataset", "export"),
    ),
    "drive": (
        ["drive", "{P}", "--model", "baseline:ctra", "--out", "{OUT}", "--workers", "0"],
        _IN,
    ),
    "drive --out": (
        ["drive", "bundled", "--model", "baseline:ctra", "--out", "{P}", "--workers", "0"],
        ("file", "below_file", "dataset", "export", "run"),
    ),
    "drive --model compact:": (
        ["drive", "bundled", "--model", "compact:{P}", "--out", "{OUT}", "--workers", "0"],
        (*_IN, "dataset", "export"),
    ),
}
CASES = [(name, wrong) for name, (_, wrongs) in COMMANDS.items() for wrong in wrongs]


def _tree(root: Path) -> dict[str, tuple[int, int]]:
    return {
        str(p.relative_to(root)): (p.stat().st_size, p.stat().st_mtime_ns)
        for p in sorted(root.rglob("*"))
    }


@pytest.mark.parametrize(("command", "wrong"), CASES, ids=[f"{c}-{w}" for c, w in CASES])
def test_a_wrong_path_is_one_clear_line_and_writes_nothing(folders, command, wrong):
    """Every command, given a path that is not what it needs: exit code 2, one line on
    stderr that names the path, nothing on stdout, no traceback, no file written anywhere."""
    from click.testing import CliRunner

    from stylevla.cli import main

    argv, _ = COMMANDS[command]
    root = folders["root"]
    values = {k: str(v) for k, v in folders.items()}
    path = values[wrong]
    args = [a.format(P=path, OUT=root / "out", **values) for a in argv]
    before = _tree(root)
    result = CliRunner().invoke(main, args)
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert result.exit_code == 2, (result.exit_code, result.output, result.exception)
    assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr
    assert Path(path).name in lines[0], lines[0]
    assert result.stdout == "" and "Traceback" not in result.output
    assert _tree(root) == before


# --------------------------------------------------------------------------- eval options
def test_eval_help_lists_every_model_prefix_the_registry_knows():
    import re

    from click.testing import CliRunner

    from stylevla.cli import main
    from stylevla.eval.runners import RUNNERS, make_runner
    from stylevla.eval.runners.baselines import BASELINES

    for command in ("eval", "serve"):
        text = CliRunner().invoke(main, [command, "--help"]).output
        text = re.sub(r"-\s+", "-", " ".join(text.split()))  # undo the wrapping
        for prefix in RUNNERS:
            assert f"{prefix}:" in text, (command, prefix)
        for name in BASELINES:
            assert name in text, (command, name)
    assert "compact:RUN_DIR" in text
    for prefix in RUNNERS:  # every prefix listed is one make_runner dispatches on
        try:
            make_runner(f"{prefix}:/nonexistent")
        except Exception as exc:  # any error but "unknown prefix"
            assert "unknown model prefix" not in str(exc), prefix


def test_eval_without_a_training_split_says_why_and_takes_other_filters(folders, tmp_path):
    """An export with no training split has no style_filters.json: the report says why the
    adherence columns are empty (and still computes the contrast, which needs no filters);
    --style-filters takes another export's filters and fills them."""
    from click.testing import CliRunner

    from stylevla.cli import main
    from stylevla.export.llava import export_dataset

    test_only = tmp_path / "test_only"
    export_dataset(folders["dataset"], test_only, include_all=True, ratios=(0, 0, 1))
    assert not (test_only / "style_filters.json").exists()
    base = ["eval", str(test_only), "--model", "baseline:ctra"]
    res = CliRunner().invoke(main, [*base, "--out", str(tmp_path / "plain")])
    assert res.exit_code == 0, res.output
    assert "empty: Adherent (%): no style_filters.json" in " ".join(res.stdout.split())
    report = (tmp_path / "plain" / "report.md").read_text()
    assert "Empty columns" in report and "--style-filters" in report
    assert "Style adherence not computed" in report
    adh = json.loads((tmp_path / "plain" / "metrics.json").read_text())["adherence"]
    assert adh["unavailable"] and isinstance(adh["contrast"]["overall"]["cases"], int)

    filters = folders["export"] / "style_filters.json"
    res = CliRunner().invoke(
        main, [*base, "--out", str(tmp_path / "filtered"), "--style-filters", str(filters)]
    )
    assert res.exit_code == 0, res.output
    metrics = json.loads((tmp_path / "filtered" / "metrics.json").read_text())
    model = metrics["adherence"]["model"]
    assert metrics["adherence"]["style_filters"] == str(filters)
    assert model["adherent_rate_all"] is not None and model["nearest_accuracy_all"] is not None
    assert "Style adherence not computed" not in (tmp_path / "filtered" / "report.md").read_text()

    res = CliRunner().invoke(
        main, [*base, "--out", str(tmp_path / "bad"), "--style-filters", str(folders["file"])]
    )
    assert res.exit_code == 2 and "not a style_filters.json" in res.stderr
    dataset_filter = folders["dataset"] / "filter.json"  # fitted on the planner's 0.1 s features
    dataset_filter.write_bytes(filters.read_bytes())
    try:
        res = CliRunner().invoke(
            main, [*base, "--out", str(tmp_path / "bad"), "--style-filters", str(dataset_filter)]
        )
    finally:
        dataset_filter.unlink()
    assert res.exit_code == 2 and "dataset's conformance filter" in res.stderr
    assert not (tmp_path / "bad").exists()
