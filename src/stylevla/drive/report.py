"""Closed-loop tables: a DRIVE_DIR's ``metrics.json`` / ``report.md``, and ``stylevla report``
with drive runs beside evaluation runs.

Design: ``drive_metrics`` turns the lines of ``episodes.jsonl`` into ``metrics.json`` (the
aggregates of ``drive.metrics`` per style and over all, the planner reference's rates on the
same episodes, the style features and the style-order agreement); everything else here is text
from those dicts. ``compare_drives`` is what ``stylevla report`` calls when it is given drive
runs: the evaluation runs among its arguments go through ``eval.evaluate.compare_runs`` as
before (``report.md``, ``comparison.*``, figures), and a closed-loop section — one row per drive
run and per style, with the open-loop Score of the evaluation run of the same model where one
is given — is appended to ``report.md`` and written as ``closed_loop.{md,csv,json}``.
"""

from __future__ import annotations

import csv
import io
import json
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from stylevla.dataset.store import atomic_write_json, atomic_write_text
from stylevla.drive.metrics import ORDER_FEATURES, aggregate, style_order
from stylevla.styles import STYLES

METRICS_VERSION = 1
CLOSED_LOOP_NAME = "closed_loop"

#: (key, header, format, percent) of the closed-loop table columns.
COLUMNS: tuple[tuple[str, str, str, bool], ...] = (
    ("episodes", "episodes", "{:d}", False),
    ("goal_rate", "goal (%)", "{:.1f}", True),
    ("collision_rate", "collision (%)", "{:.1f}", True),
    ("at_fault_collision_rate", "at fault (%)", "{:.1f}", True),
    ("off_road_rate", "off-road (%)", "{:.1f}", True),
    ("score", "CL score", "{:.3f}", False),
    ("progress_ratio", "progress", "{:.2f}", False),
    ("ttc_within_bound_rate", "TTC ok (%)", "{:.1f}", True),
    ("comfort_rate", "comfort (%)", "{:.1f}", True),
    ("speed_compliance", "speed compl.", "{:.3f}", False),
    ("answer_failure_rate", "failed answers (%)", "{:.1f}", True),
    ("tick_ms", "ms/tick", "{:.1f}", False),
)
FEATURE_HEADERS = {
    "mean_speed": "mean speed (m/s)",
    "rms_acceleration": "RMS acc. (m/s²)",
    "rms_jerk": "RMS jerk (m/s³)",
    "path_length": "path (m)",
    "mean_clearance": "clearance (m)",
}

NOTES = (
    "- **goal / collision / at fault / off-road**: shares of episodes ending at the goal, in a "
    "collision (any; *at fault* as nuPlan classifies them), off the road (a corner > 0.3 m off "
    "it). **CL score**: nuPlan's closed-loop form — (no at-fault collision) × (drivable area) × "
    "(making progress) × the weighted mean of TTC ≥ 0.95 s (5), progress ratio (5), speed-limit "
    "compliance (4, maps with limits only) and comfort (2); **progress**: the route progress "
    "ratio to the planner of the same style in the same loop (docs/closed_loop.md).\n"
    "- **failed answers**: ticks whose answer did not parse (or the runner failed, or the planner "
    "had no plan): the ego kept its previous plan. **ms/tick**: the policy's answer time per "
    "tick (rendering and prompt writing not included).\n"
)


def _fmt(value: Any, fmt: str, percent: bool) -> str:
    if value is None or (isinstance(value, float) and value != value):
        return "–"
    return fmt.format(100 * value if percent else value)


def _row(block: Mapping[str, Any]) -> dict[str, Any]:
    out = {k: block.get(k) for k, *_ in COLUMNS}
    mean = block.get("tick_seconds_mean")
    out["tick_ms"] = None if mean is None else 1000.0 * mean
    return out


def _md_table(first: str, rows: Sequence[tuple[str, Mapping[str, Any]]]) -> str:
    head = "| " + " | ".join([first, *(h for _, h, _, _ in COLUMNS)]) + " |"
    sep = "|" + "---|" * (len(COLUMNS) + 1)
    lines = [head, sep]
    for name, r in rows:
        cells = [_fmt(r.get(k), f, p) for k, _, f, p in COLUMNS]
        lines.append("| " + " | ".join([name, *cells]) + " |")
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------ metrics.json
def _reference_block(lines: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    refs = [ln["reference"] for ln in lines]
    n = len(refs)

    def rate(key: str) -> float | None:
        return sum(bool(r[key]) for r in refs) / n if n else None

    return {
        "episodes": n,
        "goal_rate": rate("goal_reached"),
        "collision_rate": rate("collision"),
        "at_fault_collision_rate": rate("at_fault_collision"),
        "off_road_rate": rate("off_road"),
    }


def drive_metrics(lines: Sequence[Mapping[str, Any]], meta: Mapping[str, Any]) -> dict[str, Any]:
    """``metrics.json`` of a DRIVE_DIR from its episode lines and ``drive_meta.json``."""
    lines = sorted(lines, key=lambda ln: ln["id"])
    styles = [s for s in STYLES if any(ln["style"] == s for ln in lines)]
    per_style = {s: aggregate([ln["metrics"] for ln in lines if ln["style"] == s]) for s in styles}
    model_f: dict[tuple[str, int], dict[str, Any]] = {}
    ref_f: dict[tuple[str, int], dict[str, Any]] = {}
    for ln in lines:
        key = (ln["scenario_id"], int(ln["planning_problem_id"]))
        model_f.setdefault(key, {})[ln["style"]] = ln["metrics"]["features"]
        ref_f.setdefault(key, {})[ln["style"]] = ln["reference"]["features"]
    return {
        "version": METRICS_VERSION,
        "kind": "drive",
        "model": meta.get("model"),
        "config": meta.get("config"),
        "scenarios": len(model_f),
        "overall": aggregate([ln["metrics"] for ln in lines]) if lines else {"episodes": 0},
        "per_style": per_style,
        "reference": {
            "model": "planner:commanded",
            "overall": _reference_block(lines),
            "per_style": {
                s: _reference_block([ln for ln in lines if ln["style"] == s]) for s in styles
            },
            "features": {
                s: {
                    f: _mean([ln["reference"]["features"][f] for ln in lines if ln["style"] == s])
                    for f in ORDER_FEATURES
                }
                for s in styles
            },
        },
        "style_order": style_order(model_f, ref_f),
        "reactive": {
            "episodes_with_reactive_agents": sum(1 for ln in lines if ln.get("reactive_agents")),
            "episodes_where_agents_left_their_log": sum(
                1 for ln in lines if ln.get("agents_left_log")
            ),
        },
    }


def _mean(values: Sequence[Any]) -> float | None:
    vals = [float(v) for v in values if v is not None]
    return sum(vals) / len(vals) if vals else None


# ------------------------------------------------------------------ report.md of a DRIVE_DIR
def _features_md(metrics: Mapping[str, Any]) -> str:
    head = (
        "| style | "
        + " | ".join(f"{FEATURE_HEADERS[f]} model / planner" for f in ORDER_FEATURES)
        + " |"
    )
    lines = [head, "|" + "---|" * (len(ORDER_FEATURES) + 1)]
    ref = (metrics.get("reference") or {}).get("features") or {}
    for s, block in (metrics.get("per_style") or {}).items():
        cells = []
        for f in ORDER_FEATURES:
            mine, theirs = block["features"].get(f), (ref.get(s) or {}).get(f)
            cells.append(f"{_fmt(mine, '{:.2f}', False)} / {_fmt(theirs, '{:.2f}', False)}")
        lines.append(f"| {s} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _order_line(order: Mapping[str, Any] | None) -> str:
    if not order or not order.get("pooled"):
        return "no scenario with two styles driven by both the model and the planner\n"
    p = order["pooled"]
    return (
        f"**{_fmt(p['rate'], '{:.1f}', True)} %** of {p['cases']} cases (style pairs × features "
        f"where the planner's two drives differ) in the planner's order, over "
        f"{order['scenarios']} scenarios; mean of the per-scenario shares "
        f"{_fmt(order.get('per_scenario_mean'), '{:.1f}', True)} % (the planner itself: 100 %)\n"
    )


def drive_report_markdown(metrics: Mapping[str, Any]) -> str:
    cfg = metrics.get("config") or {}
    overall = metrics.get("overall") or {}
    rows = [(s, _row(b)) for s, b in (metrics.get("per_style") or {}).items()]
    rows.append(("**all**", _row(overall)))
    ref = metrics.get("reference") or {}
    ref_rows = [(s, b) for s, b in (ref.get("per_style") or {}).items()]
    ref_rows.append(("**all**", ref.get("overall") or {}))
    ref_table = [
        "| style | goal (%) | collision (%) | at fault (%) | off-road (%) |",
        "|---|---|---|---|---|",
    ]
    for s, b in ref_rows:
        ref_table.append(
            f"| {s} | "
            + " | ".join(
                _fmt(b.get(k), "{:.1f}", True)
                for k in ("goal_rate", "collision_rate", "at_fault_collision_rate", "off_road_rate")
            )
            + " |"
        )
    reactive = metrics.get("reactive") or {}
    prediction = cfg.get("planner_prediction")
    foresees = (
        ""
        if prediction is None
        else f"; it foresees the others by {prediction} "
        f"(headway {cfg.get('planner_prediction_headway_s')} s), the reference by the log"
    )
    parts = [
        f"# Closed loop: {metrics.get('model')}{foresees}\n",
        f"View {cfg.get('view')}, agents {cfg.get('agents')}, tracker {cfg.get('tracker')}, "
        f"horizon {cfg.get('horizon_s')} s, time limit {cfg.get('max_seconds')} s, "
        f"{'held-out' if cfg.get('held_out_commands') else 'training'} command paraphrases; "
        f"{overall.get('episodes', 0)} episodes on {metrics.get('scenarios', 0)} planning problems.\n",
        _md_table("style", rows),
        NOTES,
        "## The planner on the same episodes (the reference, planner:commanded)\n",
        "\n".join(ref_table) + "\n",
        "## Style in closed loop (Table II features of the driving: the model / the planner)\n",
        _features_md(metrics),
        "## Style order\n",
        _order_line(metrics.get("style_order")),
        "## End reasons and failed answers\n",
        f"End reasons: {json.dumps(overall.get('end_reasons') or {})}; failed answers by class: "
        f"{json.dumps(overall.get('failure_classes') or {})}.\n",
    ]
    if cfg.get("agents") == "reactive":
        parts.append(
            f"Reactive agents: {reactive.get('episodes_with_reactive_agents', 0)} episodes had "
            f"agents that can react; in {reactive.get('episodes_where_agents_left_their_log', 0)} "
            "some left their log because of the ego.\n"
        )
    return "\n".join(parts)


def write_drive_report(drive_dir: str | os.PathLike[str], metrics: Mapping[str, Any]) -> Path:
    from stylevla.drive.run import REPORT_NAME

    return atomic_write_text(Path(drive_dir) / REPORT_NAME, drive_report_markdown(metrics))


# ------------------------------------------------------------------ stylevla report
def _label(metrics: Mapping[str, Any]) -> str:
    cfg = metrics.get("config") or {}
    return f"{metrics.get('model')} ({cfg.get('view')}, {cfg.get('agents')}, {cfg.get('tracker')})"


def compare_drives(
    drive_dirs: Sequence[str | os.PathLike[str]],
    eval_dirs: Sequence[str | os.PathLike[str]],
    out_dir: str | os.PathLike[str],
) -> Path:
    """``stylevla report`` with drive runs (module docstring); returns the path of report.md."""
    from stylevla.drive.run import METRICS_NAME, evaluate_drive

    out_dir = Path(out_dir)
    open_loop: dict[str, dict[str, Any]] = {}
    if eval_dirs:
        from stylevla.eval.evaluate import compare_runs

        report = compare_runs(list(eval_dirs), out_dir)
        for d in eval_dirs:
            path = Path(d) / METRICS_NAME
            m = json.loads(path.read_text(encoding="utf-8"))
            open_loop.setdefault(str(m.get("model")), m)
        head = report.read_text(encoding="utf-8")
    else:
        out_dir.mkdir(parents=True, exist_ok=True)
        head = "# Comparison of runs\n"
        atomic_write_json(
            out_dir / "comparison.json", {"runs": [], "closed_loop": CLOSED_LOOP_NAME}
        )
    runs = []
    for d in drive_dirs:
        path = Path(d) / METRICS_NAME
        runs.append(
            (
                Path(d),
                evaluate_drive(d)
                if not path.is_file()
                else json.loads(path.read_text(encoding="utf-8")),
            )
        )
    records = []
    for d, m in runs:
        ol = open_loop.get(str(m.get("model")))
        row = _row(m.get("overall") or {})
        order = (m.get("style_order") or {}).get("pooled") or {}
        records.append(
            {
                "run": _label(m),
                "drive_dir": str(d),
                "style": "all",
                **row,
                "style_order": order.get("rate"),
                "open_loop_score": None if ol is None else (ol.get("overall") or {}).get("score"),
            }
        )
        for s, b in (m.get("per_style") or {}).items():
            records.append(
                {
                    "run": _label(m),
                    "drive_dir": str(d),
                    "style": s,
                    **_row(b),
                    "style_order": None,
                    "open_loop_score": None
                    if ol is None
                    else ((ol.get("per_style") or {}).get(s) or {}).get("score"),
                }
            )
    text = closed_loop_markdown(runs, records, bool(eval_dirs))
    atomic_write_text(out_dir / f"{CLOSED_LOOP_NAME}.md", text)
    atomic_write_json(out_dir / f"{CLOSED_LOOP_NAME}.json", {"runs": records})
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(records[0]) if records else ["run"])
    writer.writeheader()
    for rec in records:
        writer.writerow({k: "" if v is None else v for k, v in rec.items()})
    atomic_write_text(out_dir / f"{CLOSED_LOOP_NAME}.csv", buf.getvalue())
    return atomic_write_text(out_dir / "report.md", head.rstrip("\n") + "\n\n" + text)


def closed_loop_markdown(
    runs: Sequence[tuple[Path, Mapping[str, Any]]],
    records: Sequence[Mapping[str, Any]],
    with_open_loop: bool,
) -> str:
    overall = [(r["run"], r) for r in records if r["style"] == "all"]
    out = ["## Closed loop (stylevla drive)\n", _md_table("run", overall)]
    extra = ["| run | style order (%) | open-loop Score |", "|---|---|---|"]
    for r in records:
        if r["style"] == "all":
            extra.append(
                f"| {r['run']} | {_fmt(r['style_order'], '{:.1f}', True)} | "
                f"{_fmt(r['open_loop_score'], '{:.3f}', False)} |"
            )
    out.append("\n".join(extra) + "\n")
    if not with_open_loop:
        out.append("(no evaluation run given: the open-loop Score column is empty)\n")
    out.append("### Per style\n")
    for d, m in runs:
        rows = [(r["style"], r) for r in records if r["run"] == _label(m) and r["style"] != "all"]
        out.append(f"**{_label(m)}** — {d}\n")
        out.append(_md_table("style", rows))
    out.append(NOTES)
    return "\n".join(out)
