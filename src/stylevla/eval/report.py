"""Markdown/CSV/JSON reports of evaluated runs (``metrics.json``) — one run, or several compared.

Design: pure text from ``metrics.json`` dicts (this module never evaluates: ``eval.evaluate``
computes the numbers and calls it). One row builder (``table_row``) turns a ``metrics.json`` dict into the paper's columns
(Score, PSR, MR, ADE, FDE, KCE, Time) plus generation rate, MAE_v, MAE_heading and style
adherence, so ``report.md`` of a run, ``stylevla report``'s side-by-side table, its CSV and its
JSON all show the same numbers. Rates print as percent. Which form each column uses is stated
under every table (``FORM_NOTES``).
"""

from __future__ import annotations

import csv
import io
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from stylevla.dataset.store import atomic_write_json, atomic_write_text
from stylevla.eval.command_response import FEATURES as RESPONSE_FEATURES

#: The report of a run (RUN_DIR) and of a comparison (REPORT_DIR).
REPORT_NAME = "report.md"

#: (key, header, format) of the table columns, in order.
COLUMNS: tuple[tuple[str, str, str], ...] = (
    ("score", "Score", "{:.3f}"),
    ("score_table", "Score (agg.)", "{:.3f}"),
    ("psr", "PSR (%)", "{:.2f}"),
    ("mr", "MR (%)", "{:.2f}"),
    ("ade", "ADE (m)", "{:.3f}"),
    ("fde", "FDE (m)", "{:.3f}"),
    ("kce", "KCE (m)", "{:.3f}"),
    ("time_s", "Time (s)", "{:.2f}"),
    ("generation_rate", "Gen. (%)", "{:.1f}"),
    ("mae_v", "MAE_v (m/s)", "{:.3f}"),
    ("mae_heading", "MAE_θ (rad)", "{:.4f}"),
    ("command_response", "Cmd. resp. (%)", "{:.1f}"),
    ("effect_size", "Effect", "{:.2f}"),
    ("identification", "Future id. (%)", "{:.1f}"),
    ("score_counterfactual", "CF Score", "{:.3f}"),
    ("adherence", "Adherent (%)", "{:.1f}"),
)
_PERCENT = {
    "psr",
    "mr",
    "generation_rate",
    "adherence",
    "nearest_accuracy",
    "contrast",
    "command_response",
    "identification",
}
#: (key, header) of the command-response table, in order (``response_row``).
RESPONSE_COLUMNS: tuple[tuple[str, str, str], ...] = (
    ("command_response", "Cmd. resp. (%)", "{:.1f}"),
    ("mean_speed", "speed (%)", "{:.1f}"),
    ("rms_acceleration", "RMS acc. (%)", "{:.1f}"),
    ("rms_jerk", "RMS jerk (%)", "{:.1f}"),
    ("min_clearance", "clearance (%)", "{:.1f}"),
    ("lateral_offset", "lat. offset (%)", "{:.1f}"),
    ("effect_size", "Effect", "{:.2f}"),
    ("identification", "Future id. (%)", "{:.1f}"),
    ("score_factual", "Factual Score", "{:.3f}"),
    ("score_counterfactual", "CF Score", "{:.3f}"),
)
_RESPONSE_PERCENT = {
    "command_response",
    "mean_speed",
    "rms_acceleration",
    "rms_jerk",
    "min_clearance",
    "lateral_offset",
    "identification",
}

FORM_NOTES = (
    "- **Score**: per-sample S_final averaged over all samples of the split (a failed or missing "
    "generation scores 0); **Score (agg.)**: the formula on the aggregates (PSR/MR over all "
    "samples, the rest over generated ones), as a table row reads (docs/evaluation.md).\n"
    "- **PSR, MR**: over all samples, a failure (including a sample with no prediction line) "
    "counting as PSR 0 / MR 1.\n"
    "- **ADE, FDE, KCE, MAE_v, MAE_θ**: means over generated samples only (a missing trajectory "
    "has no distance).\n"
    "- **Time**: mean inference seconds per sample with a prediction line (failures included); "
    "**Gen.**: generated / all samples.\n"
    "- **Cmd. resp.**: command response, the style number: each queried state asked with every "
    "style's command (same frame, history, agents, goal); over style pairs and features (mean "
    "speed, RMS acceleration, RMS jerk, min. clearance, lateral offset at the horizon) where the "
    "planner's two futures differ, the share where the two answers differ in the same direction "
    "(a tie or a failed answer disagrees): a model that ignores the command scores 0 %, the "
    "planner's futures (oracle) 100 %. **Effect**: slope of the answers' differences on the "
    "planner's (1 = moves as much, 0 = ignores the command). **Future id.**: share of queries "
    "answered nearest to the requested style's future among the distinct ones. **CF Score**: the "
    "unified score of the answers to the other styles' commands against those styles' futures "
    "(docs/evaluation.md).\n"
    "- **Adherent**: share of all samples whose prediction has conformance S > threshold under the "
    "requested style's Gaussian (features at 2 Hz, like the training ground truth the Gaussians "
    "were fitted on). Like the factual contrast below it asks each state only for the style "
    "that produced it, so a model can score it by continuing the history: read it beside "
    "command response.\n"
)

PAPER_NOTE = (
    "The paper's best score, 0.55 (Qwen3-VL-4B fine-tuned on the paper's own data, BEV, Table III), "
    "is not directly comparable: other data, another split and another model; and the paper does "
    "not say at which level it applies the score formula (0.55 is reachable only in the per-sample "
    "form, see docs/evaluation.md)."
)


def _get(d: Mapping[str, Any] | None, *keys: str) -> Any:
    for k in keys:
        if not isinstance(d, Mapping):
            return None
        d = d.get(k)
    return d


def table_row(metrics: Mapping[str, Any], block: Mapping[str, Any] | None = None) -> dict:
    """The table's values (rates as fractions, None where undefined) of a run or a subset.

    ``block`` is ``metrics["overall"]`` by default (or one of ``metrics["per_style"]``);
    adherence columns come from ``metrics["adherence"]`` (overall or that style).
    """
    b = metrics.get("overall", {}) if block is None else block
    style = None
    if block is not None:
        style = next((s for s, v in (metrics.get("per_style") or {}).items() if v is block), None)
    adh = metrics.get("adherence") or {}
    model = adh.get("model") or {}
    contrast = adh.get("contrast") or {}
    if style is not None:
        model = (model.get("per_style") or {}).get(style) or {}
        contrast_block = (contrast.get("per_style") or {}).get(style) or {}
    else:
        contrast_block = contrast.get("overall") or {}
    response = {}
    if style is None:
        response = response_row((metrics.get("command_response") or {}).get("model"))
    return {
        "command_response": response.get("command_response"),
        "effect_size": response.get("effect_size"),
        "identification": response.get("identification"),
        "score_counterfactual": response.get("score_counterfactual"),
        "score": b.get("score"),
        "score_table": b.get("score_table"),
        "psr": b.get("psr_all"),
        "mr": b.get("mr_all"),
        "ade": b.get("ade"),
        "fde": b.get("fde"),
        "kce": b.get("kce"),
        "time_s": b.get("mean_time_s"),
        "generation_rate": b.get("generation_rate"),
        "mae_v": b.get("mae_v"),
        "mae_heading": b.get("mae_heading"),
        "adherence": model.get("adherent_rate_all"),
        "nearest_accuracy": model.get("nearest_accuracy_all"),
        "contrast": contrast_block.get("agreement_all"),
    }


def response_row(block: Mapping[str, Any] | None) -> dict[str, Any]:
    """``RESPONSE_COLUMNS`` values (rates as fractions) of one ``command_response`` block (the
    model's or a reference's); all None without one."""
    if not block:
        return {k: None for k, _, _ in RESPONSE_COLUMNS}
    feats = block.get("features") or {}
    return {
        "command_response": _get(block, "pooled", "rate"),
        **{f: _get(feats, f, "rate") for f in RESPONSE_FEATURES},
        "effect_size": _get(block, "pooled", "effect_size"),
        "identification": _get(block, "identification", "rate"),
        "score_factual": _get(block, "factual", "score"),
        "score_counterfactual": _get(block, "counterfactual", "score"),
    }


def _fmt(key: str, fmt: str, value: Any, percent: set[str] = _PERCENT) -> str:
    if value is None:
        return "–"
    v = float(value) * (100.0 if key in percent else 1.0)
    return fmt.format(v)


def response_table(rows: Sequence[tuple[str, Mapping[str, Any]]], first: str = "model") -> str:
    """The command-response table (``RESPONSE_COLUMNS``) of named ``response_row``s."""
    head = "| " + " | ".join([first, *(h for _, h, _ in RESPONSE_COLUMNS)]) + " |"
    lines = [head, "|---|" + "---:|" * len(RESPONSE_COLUMNS)]
    for name, row in rows:
        cells = [_fmt(k, f, row.get(k), _RESPONSE_PERCENT) for k, _, f in RESPONSE_COLUMNS]
        lines.append("| " + " | ".join([name, *cells]) + " |")
    return "\n".join(lines) + "\n"


def reference_rows(response: Mapping[str, Any] | None) -> list[tuple[str, dict[str, Any]]]:
    """The reference rows (oracle: the ceiling; rollout-style reader: a model that reads the
    style off the history) of a run's ``command_response``."""
    refs = (response or {}).get("references") or {}
    names = {"oracle": "oracle (ceiling)", "rollout_style": "rollout-style reader (reference 0)"}
    return [(label, response_row(refs.get(key))) for key, label in names.items() if key in refs]


_NO_RESPONSE = (
    "Not measured: the run asked no counterfactual queries (`--counterfactual none`, or no "
    "state where two styles' planner futures differ by the tolerance).\n"
)


def _response_md(metrics: Mapping[str, Any]) -> str:
    response = metrics.get("command_response")
    if not response:
        return _NO_RESPONSE
    model = response.get("model") or {}
    settings = response.get("settings") or {}
    out = [
        f"{response.get('states')} states ({settings.get('mode')}; limit "
        f"{settings.get('limit')}), {response.get('queries')} queries (every style's command on "
        f"each state, the factual one included); failures: "
        + (", ".join(f"`{k}` {v}" for k, v in (response.get("failures") or {}).items()) or "none")
        + ".\n",
        response_table(
            [(str(metrics.get("model")), response_row(model)), *reference_rows(response)]
        ),
        "Without the half-tolerance margin (any answer difference of the right sign counts): "
        f"{_fmt('r', '{:.1f}', (model.get('pooled') or {}).get('rate_any_difference'), {'r'})} %"
        " — a command-blind model with noisy answers gets about half of the non-tied cases "
        "there.\n",
        "Per style pair (pooled over the features; cases where the planner's two futures "
        "differ):\n",
        "| pair | cases | agree | rate (%) | rate over answered (%) |",
        "|---|---:|---:|---:|---:|",
    ]
    for pair, c in (model.get("pairs") or {}).items():
        rate, answered = (
            _fmt("r", "{:.1f}", c.get("rate"), {"r"}),
            _fmt("r", "{:.1f}", c.get("rate_answered"), {"r"}),
        )
        out.append(f"| {pair} | {c.get('cases')} | {c.get('agree')} | {rate} | {answered} |")
    out += [
        "",
        "Per feature (tolerance: a pair counts where the planner's futures differ by more):\n",
        "| feature | tolerance | cases | agree | rate (%) | effect size |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    tol = model.get("tolerance") or {}
    for name, c in (model.get("features") or {}).items():
        out.append(
            f"| {name} | {tol.get(name)} | {c.get('cases')} | {c.get('agree')} | "
            f"{_fmt('r', '{:.1f}', c.get('rate'), {'r'})} | "
            f"{_fmt('e', '{:.2f}', c.get('effect_size'))} |"
        )
    return "\n".join(out) + "\n"


def _why_empty(metrics: Mapping[str, Any], key: str) -> str:
    """Why the column ``key`` of a run's row has no value."""
    counts = metrics.get("counts") or {}
    adh = metrics.get("adherence") or {}
    if not counts.get("samples"):
        return "the split has no samples"
    if key == "adherence":
        return adh.get("unavailable") or "no generated sample to score"
    if key in _FROM_RESPONSE and not metrics.get("command_response"):
        return _NO_RESPONSE.strip().removeprefix("Not measured: ").rstrip(".")
    if key == "time_s":
        return "no prediction line was timed"
    if not counts.get("generated"):
        return "no sample was generated (see the failures)"
    return "no case to compute it on"


#: ``table_row`` columns that come from the run's ``command_response`` block.
_FROM_RESPONSE = ("command_response", "effect_size", "identification", "score_counterfactual")


def empty_column_notes(metrics: Mapping[str, Any]) -> list[str]:
    """One line per reason why columns of the run's table row are empty ("–"), naming them."""
    row = table_row(metrics)
    by_reason: dict[str, list[str]] = {}
    for key, header, _ in COLUMNS:
        if row.get(key) is None:
            by_reason.setdefault(_why_empty(metrics, key), []).append(header)
    return [f"{', '.join(headers)}: {why}" for why, headers in by_reason.items()]


def _empty_md(named: Sequence[tuple[str | None, Mapping[str, Any]]]) -> str:
    """ "Empty columns" bullet list for runs (name None: a one-run report)."""
    lines = [
        f"- {f'{name}: ' if name else ''}{note}"
        for name, metrics in named
        for note in empty_column_notes(metrics)
    ]
    return ("Empty columns (–):\n\n" + "\n".join(lines) + "\n") if lines else ""


def _md_table(rows: Sequence[tuple[str, Mapping[str, Any]]], first: str) -> str:
    head = "| " + " | ".join([first, *(h for _, h, _ in COLUMNS)]) + " |"
    sep = "|---|" + "---:|" * len(COLUMNS)
    lines = [head, sep]
    for name, row in rows:
        cells = [_fmt(k, f, row.get(k)) for k, _, f in COLUMNS]
        lines.append("| " + " | ".join([name, *cells]) + " |")
    return "\n".join(lines) + "\n"


def _source_cells(block: Mapping[str, Any] | None) -> list[str]:
    if not block:
        return ["–"] * 5
    n = block.get("n_samples")
    return [
        "–" if n is None else str(int(n)),
        _fmt("score", "{:.3f}", block.get("score")),
        _fmt("psr", "{:.1f}", block.get("psr_all")),
        _fmt("mr", "{:.1f}", block.get("mr_all")),
        _fmt("ade", "{:.2f}", block.get("ade")),
    ]


def source_md(names: Sequence[str], all_metrics: Sequence[Mapping[str, Any]]) -> str:
    """Per traffic source (``metrics["per_source"]``, from the export's scenario sources):
    samples, Score, PSR, MR and ADE of each run; the sources in the order they first appear
    (each run lists the most samples first)."""
    sources: list[str] = []
    for m in all_metrics:
        for src in m.get("per_source") or {}:
            if src not in sources:
                sources.append(src)
    if not sources:
        return (
            "No traffic sources: the export was written without `scenario_sources` in "
            "`export_meta.json` (re-export to get them).\n"
        )
    lines = [
        "| model | source | samples | Score | PSR (%) | MR (%) | ADE (m) |",
        "|---|---|---:|---:|---:|---:|---:|",
    ]
    for src in sources:
        for name, m in zip(names, all_metrics, strict=True):
            cells = _source_cells((m.get("per_source") or {}).get(src))
            lines.append("| " + " | ".join([name, src, *cells]) + " |")
    return "\n".join(lines) + "\n"


def _confusion_md(adh: Mapping[str, Any]) -> str:
    part = adh.get("model") or {}
    styles = part.get("styles") or []
    conf = part.get("confusion") or []
    if not styles:
        return ""
    lines = ["| requested \\ assigned | " + " | ".join(styles) + " |"]
    lines.append("|---|" + "---:|" * len(styles))
    for s, row in zip(styles, conf, strict=False):
        lines.append(f"| {s} | " + " | ".join(str(int(x)) for x in row) + " |")
    return "\n".join(lines) + "\n"


def _adherence_md(adh: Mapping[str, Any] | None) -> str:
    if not adh:
        return "No `style_filters.json` in the export: style adherence not computed.\n"
    if adh.get("unavailable"):
        return f"Style adherence not computed: {adh['unavailable']}.\n\n" + _contrast_md(adh)
    m, g = adh.get("model") or {}, adh.get("ground_truth") or {}

    def pct(x: Any) -> str:
        return "–" if x is None else f"{100 * float(x):.1f}"

    def num(x: Any) -> str:
        return "–" if x is None else f"{float(x):.1f}"

    out = [
        f"Threshold S > {m.get('threshold', 80)}; rates over all samples (over generated in "
        "brackets).\n",
        "| | mean S | adherent (%) | nearest-style acc. (%) |",
        "|---|---:|---:|---:|",
        f"| model | {num(m.get('mean_conformance'))} | {pct(m.get('adherent_rate_all'))} "
        f"({pct(m.get('adherent_rate'))}) | {pct(m.get('nearest_accuracy_all'))} "
        f"({pct(m.get('nearest_accuracy'))}) |",
        f"| ground truth (ceiling) | {num(g.get('mean_conformance'))} | "
        f"{pct(g.get('adherent_rate_all'))} | {pct(g.get('nearest_accuracy_all'))} |",
        "",
        "Nearest-style confusion of the model's predictions:\n",
        _confusion_md(adh),
    ]
    return "\n".join(out) + "\n" + _contrast_md(adh)


def _contrast_md(adh: Mapping[str, Any]) -> str:
    """The style-contrast table of ``metrics["adherence"]`` (needs no style filters)."""

    def pct(x: Any) -> str:
        return "–" if x is None else f"{100 * float(x):.1f}"

    out = [
        "Factual style contrast (each state asked only for the style that produced it, so "
        "continuing the history already lands on the requested style's side: a style-blind "
        "constant-velocity extrapolation can score high here; the style number is command "
        "response above). Cases where the ground truth of the requested style differs from "
        "another style's beyond the tolerance; the ground truth agrees in all of them:\n",
        "| feature | cases | generated | agree | agreement (%) | agreement, all (%) |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    contrast = adh.get("contrast") or {}
    feats = dict(contrast.get("features") or {})
    if contrast.get("overall"):
        feats["overall"] = contrast["overall"]
    for name, c in feats.items():
        out.append(
            f"| {name} | {c.get('cases')} | {c.get('cases_generated')} | {c.get('agree')} | "
            f"{pct(c.get('agreement'))} | {pct(c.get('agreement_all'))} |"
        )
    return "\n".join(out) + "\n"


def run_report_markdown(metrics: Mapping[str, Any]) -> str:
    """The text of ``report.md`` for one run's metrics."""
    c = metrics.get("counts") or {}
    t = metrics.get("timing") or {}
    parts = [
        f"# Evaluation: {metrics.get('model')}\n",
        f"Split `{metrics.get('split')}` of `{metrics.get('export_dir')}`, horizon "
        f"{metrics.get('horizon')} s: {c.get('samples')} samples, {c.get('predictions')} "
        f"prediction lines, {c.get('generated')} generated, {c.get('missing')} missing "
        "(counted as failures).\n",
        _md_table([(str(metrics.get("model")), table_row(metrics))], "model"),
        _empty_md([(None, metrics)]),
        FORM_NOTES,
        "## Per style\n",
        _md_table(
            [(s, table_row(metrics, b)) for s, b in (metrics.get("per_style") or {}).items()],
            "style",
        ),
        "## Per traffic source\n",
        source_md([str(metrics.get("model"))], [metrics]),
        "## Failures\n",
        "\n".join(f"- `{k}`: {v}" for k, v in (c.get("failures") or {}).items()) or "none",
        "",
        "\n## Timing\n",
        f"mean {t.get('mean_s')} s, median {t.get('median_s')} s, total {t.get('total_s')} s "
        f"over {t.get('n_timed')} timed samples; generation rate {t.get('generation_rate')}.\n",
        "## Command response (does the answer follow the style command?)\n",
        _response_md(metrics),
        "## Style adherence\n",
        _adherence_md(metrics.get("adherence")),
    ]
    figs = metrics.get("figures") or []
    if figs:
        parts.append("## Figures\n")
        parts.extend(f"![{Path(f).stem}]({f})\n" for f in figs)
    return "\n".join(parts)


def write_run_report(run_dir: str | os.PathLike[str], metrics: Mapping[str, Any]) -> Path:
    """Write ``RUN_DIR/report.md`` (atomic) from the run's metrics; returns its path."""
    return atomic_write_text(Path(run_dir) / REPORT_NAME, run_report_markdown(metrics))


def run_names(models: Sequence[str], dirs: Sequence[Path]) -> list[str]:
    """Row names of compared runs: the model, with the folder name where a model repeats."""
    names = list(models)
    for i, n in enumerate(models):
        if models.count(n) > 1:
            names[i] = f"{n} ({dirs[i].name})"
    return names


def write_comparison(
    out_dir: str | os.PathLike[str],
    names: Sequence[str],
    dirs: Sequence[Path],
    all_metrics: Sequence[Mapping[str, Any]],
    fig_paths: Sequence[Path] = (),
) -> Path:
    """``report.md``, ``comparison.csv`` and ``comparison.json`` of runs' metrics side by side
    (one row per run, in order) into ``out_dir``; ``fig_paths`` are linked. Returns the path of
    ``report.md``."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    rows = [table_row(m) for m in all_metrics]
    records = [
        {
            "model": n,
            "run_dir": str(d),
            "split": m.get("split"),
            "n_samples": (m.get("counts") or {}).get("samples"),
            **r,
        }
        for n, d, m, r in zip(names, dirs, all_metrics, rows, strict=True)
    ]
    atomic_write_json(out_dir / "comparison.json", {"runs": records, "note": PAPER_NOTE})
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(records[0]) if records else ["model"])
    writer.writeheader()
    for rec in records:
        writer.writerow({k: "" if v is None else v for k, v in rec.items()})
    atomic_write_text(out_dir / "comparison.csv", buf.getvalue())
    splits = sorted({str(m.get("split")) for m in all_metrics})
    text = [
        "# Comparison of runs\n",
        f"Splits: {', '.join(splits)}"
        + (" — **different splits: rows are not comparable**" if len(splits) > 1 else "")
        + "\n",
        _md_table(list(zip(names, rows, strict=True)), "model"),
        _empty_md(list(zip(names, all_metrics, strict=True))),
        FORM_NOTES,
        f"> {PAPER_NOTE}\n",
        _compare_response_md(names, all_metrics),
        "## Per traffic source\n",
        source_md(names, all_metrics),
    ]
    if fig_paths:
        text.append("## Figures\n")
        text.extend(f"![{p.stem}]({p.relative_to(out_dir)})\n" for p in fig_paths)
    return atomic_write_text(out_dir / REPORT_NAME, "\n".join(text))


def _compare_response_md(names: Sequence[str], all_metrics: Sequence[Mapping[str, Any]]) -> str:
    """The command-response table of compared runs, with the references of the first run that
    has them (they depend only on the export's futures and the queried states)."""
    rows = []
    first = None
    states = set()
    for name, m in zip(names, all_metrics, strict=True):
        response = m.get("command_response")
        if response:
            first = first or response
            states.add(response.get("states"))
        rows.append((name, response_row((response or {}).get("model"))))
    out = ["## Command response (does the answer follow the style command?)\n"]
    if first is None:
        return "\n".join([*out, _NO_RESPONSE])
    if len(states) > 1:
        out.append(
            f"**The runs queried different numbers of states ({sorted(states)}): "
            "rows are not comparable.**\n"
        )
    out.append(response_table([*rows, *reference_rows(first)]))
    out.append(
        "A run marked – asked no counterfactual queries. The references are computed from the "
        "planner's futures on the first run's queried states.\n"
    )
    return "\n".join(out)
