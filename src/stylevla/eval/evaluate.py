"""Evaluate one run folder: predictions against the export's ground truth → metrics.json + report.

Design: ``load_run`` joins ``RUN_DIR/predictions.jsonl`` with the split's samples of
``EXPORT_DIR/llava_{split}.json`` into aligned arrays (one row per sample of the split, in
the export's order), so every number is computed once, vectorised, by the existing functions:
``per_sample_metrics`` → ``aggregate`` (means over generated samples and the all-samples PSR/MR)
→ both score forms (per-sample mean over all samples, and the formula on aggregates); then
per-style tables, style adherence (``adherence``: under ``EXPORT_DIR/style_filters.json`` or the
filters of another export passed as ``style_filters``; without any, the contrast alone and the
reason under ``adherence.unavailable``), and timing; and, when the run asked counterfactual
queries (``eval.counterfactual``), the
command-response block (``command_response``): the queried states' answers to every style's
command as (S, K, T, 5) arrays, their command response, effect sizes, future identification,
the factual and counterfactual Scores, and the same numbers of the two references (oracle and
rollout-style reader) computed from the planner's futures. A sample of the split without a prediction line counts as a failed
generation (failure ``missing``) in every all-samples number; a line whose states do not have
the ground truth's shape counts as failed too (``shape_mismatch``). ``metrics.json`` is written
atomically with NaN as ``null``; ``report.md`` and ``figures/`` come from ``report``/``plots``.
"""

from __future__ import annotations

import json
import math
import os
from collections import Counter
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from stylevla.dataset.conformance import load_filters
from stylevla.dataset.store import atomic_write_json
from stylevla.eval.command_response import reference_answers, response_metrics
from stylevla.eval.counterfactual import (
    DISTINCT_ADE_M,
    queried_states,
    query_id,
    state_style,
    style_futures,
)
from stylevla.eval.metrics import METRIC_KEYS, aggregate, per_sample_metrics
from stylevla.eval.parse import parse_answer
from stylevla.eval.report import run_names, write_comparison, write_run_report
from stylevla.eval.run import META_NAME, PREDICTIONS_NAME, read_prediction_file
from stylevla.eval.samples import load_samples
from stylevla.eval.score import mean_score, sample_scores, table_score
from stylevla.export.llava import STYLE_FILTERS_NAME, read_export_meta, read_llava_split
from stylevla.styles import STYLES

METRICS_NAME = "metrics.json"
FIGURES_DIR = "figures"
METRICS_VERSION = 2


# --------------------------------------------------------------------------- loading
def load_split(export_dir: str | os.PathLike[str], split: str) -> list[dict[str, Any]]:
    """The LLaVA records of ``EXPORT_DIR/llava_{split}.json``."""
    return read_llava_split(export_dir, split)


def read_predictions(path: str | os.PathLike[str]) -> tuple[dict[str, dict[str, Any]], int]:
    """``({id: line}, n_bad_lines)`` from a predictions.jsonl (``eval.run``'s reader); for a
    repeated id the last line wins (a resumed run appends)."""
    lines, bad = read_prediction_file(path)
    return {str(rec["id"]): rec for rec in lines}, bad


def _ground_truth(rec: dict[str, Any], horizon: float | None) -> np.ndarray:
    """The sample's own style future from ``meta``, else its parsed gpt answer."""
    meta = rec.get("meta") or {}
    fut = (meta.get("style_futures") or {}).get(meta.get("style"))
    if fut is not None:
        return np.asarray(fut, dtype=np.float64)
    answer = next(c["value"] for c in rec["conversations"] if c["from"] == "gpt")
    res = parse_answer(answer, horizon_s=horizon)
    if not res.ok:
        raise ValueError(f"sample {rec['id']}: ground-truth answer does not parse ({res.detail})")
    return np.array(res.states)


def sample_sources(
    export_dir: str | os.PathLike[str], records: Sequence[dict[str, Any]]
) -> list[str] | None:
    """The traffic source of each record's scenario (``export_meta.json``'s
    ``scenario_sources``, written by ``export``), or None for an export written without them."""
    sources = read_export_meta(export_dir).get("scenario_sources")
    if not sources:
        return None
    return [str(sources.get(str(r.get("meta", {}).get("scenario_id")), "unknown")) for r in records]


def load_run(
    run_dir: str | os.PathLike[str], export_dir: str | os.PathLike[str] | None = None
) -> dict[str, Any]:
    """Aligned arrays of one run over its split.

    Keys: ``run_dir``, ``meta`` (meta.json), ``model``, ``export_dir``, ``split``, ``horizon``,
    ``records`` (the split's LLaVA records), ``ids``, ``styles`` (requested), ``gt`` (N, T, 5),
    ``pred`` (N, T, 5; NaN where not generated), ``valid`` (N,), ``current`` (N, 5),
    ``seconds`` (N; NaN where missing), ``failure`` (N; None for generated samples, else the
    runner's label, ``missing`` or ``shape_mismatch``), ``present`` (N; a line exists),
    ``n_bad_lines``, ``unknown_ids`` (lines whose id is not in the split).
    """
    run_dir = Path(run_dir)
    meta_path = run_dir / META_NAME
    meta = json.loads(meta_path.read_text(encoding="utf-8")) if meta_path.exists() else {}
    if export_dir is None:
        if not meta.get("export_dir"):
            raise ValueError(f"{meta_path}: no export_dir; pass export_dir")
        export_dir = meta["export_dir"]
    export_dir = Path(export_dir)
    split = str(meta.get("split", "test"))
    records = load_split(export_dir, split)
    horizon = meta.get("horizon")
    if horizon is None and records:
        horizon = records[0].get("meta", {}).get("horizon")
    preds, bad = read_predictions(run_dir / PREDICTIONS_NAME)
    ids = [str(r["id"]) for r in records]
    gt = np.stack([_ground_truth(r, horizon) for r in records]) if records else np.zeros((0, 1, 5))
    n, steps = gt.shape[0], gt.shape[1]
    pred = np.full_like(gt, np.nan)
    valid = np.zeros(n, dtype=bool)
    seconds = np.full(n, np.nan)
    present = np.zeros(n, dtype=bool)
    failure: list[str | None] = []
    for i, iid in enumerate(ids):
        line = preds.get(iid)
        if line is not None:
            present[i] = True
            sec = line.get("seconds")
            if isinstance(sec, int | float) and math.isfinite(sec):
                seconds[i] = float(sec)
        states, why = _line_states(line, steps)
        failure.append(why)
        if states is not None:
            pred[i], valid[i] = states, True
    current = np.array(
        [r.get("meta", {}).get("current_state") or [0.0, 0.0, 0.0, 0.0, 0.0] for r in records],
        dtype=np.float64,
    ).reshape(n, 5)
    cf = _load_counterfactual(meta, export_dir, split, preds, steps)
    return {
        "run_dir": run_dir,
        "meta": meta,
        "model": str(meta.get("model") or run_dir.name),
        "export_dir": export_dir,
        "split": split,
        "horizon": horizon,
        "records": records,
        "ids": ids,
        "styles": [str(r.get("meta", {}).get("style") or r.get("style")) for r in records],
        "sources": sample_sources(export_dir, records),
        "gt": gt,
        "pred": pred,
        "valid": valid,
        "current": current,
        "seconds": seconds,
        "present": present,
        "failure": failure,
        "n_bad_lines": bad,
        "unknown_ids": sorted(set(preds) - set(ids) - set(cf["query_ids"])),
        "counterfactual": cf,
    }


def _line_states(line: dict[str, Any] | None, steps: int) -> tuple[np.ndarray | None, str | None]:
    """(states, None) of a parsed prediction line of ``steps`` states, else (None, failure)."""
    if line is None:
        return None, "missing"
    states = line.get("states")
    if not line.get("ok") or states is None:
        return None, str(line.get("failure") or "failed")
    arr = np.asarray(states, dtype=np.float64)
    if arr.shape != (steps, 5):
        return None, "shape_mismatch"
    return arr, None


def _load_counterfactual(
    meta: dict[str, Any],
    export_dir: Path,
    split: str,
    preds: dict[str, dict[str, Any]],
    steps: int,
) -> dict[str, Any]:
    """The queried states as aligned (S, K, ...) arrays: ``gt`` every style's future (NaN where
    missing), ``pred``/``valid`` the answer to each style's command (the factual line for the
    state's own style, ``{id}@{style}`` lines for the others), ``asked`` (a future exists, so the
    query belongs to the run), ``failure`` (S × K labels, None where valid), ``state_style``
    (index), ``current``, ``agents``, ``ids``, ``query_ids`` and the run's ``settings``. Empty
    (S = 0) for a run without counterfactual queries."""
    settings = dict(meta.get("counterfactual") or {"mode": "none"})
    k = len(STYLES)
    samples = []
    if settings.get("mode", "none") != "none":
        samples = queried_states(
            load_samples(export_dir, split, meta.get("limit")),
            settings["mode"],
            settings.get("limit"),
            float(settings.get("distinct_ade_m") or DISTINCT_ADE_M),
        )
    n = len(samples)
    gt = np.full((n, k, steps, 5), np.nan)
    pred = np.full_like(gt, np.nan)
    valid = np.zeros((n, k), dtype=bool)
    asked = np.zeros((n, k), dtype=bool)
    own = np.zeros(n, dtype=np.int64)
    failure: list[list[str | None]] = []
    query_ids: list[str] = []
    for i, sample in enumerate(samples):
        own[i] = STYLES.index(state_style(sample.meta))
        row: list[str | None] = [None] * k
        for style, fut in style_futures(sample.meta, steps).items():
            j = STYLES.index(style)
            gt[i, j], asked[i, j] = fut, True
            qid = sample.id if j == own[i] else query_id(sample.id, style)
            if j != own[i]:
                query_ids.append(qid)
            states, row[j] = _line_states(preds.get(qid), steps)
            if states is not None:
                pred[i, j], valid[i, j] = states, True
        failure.append(row)
    current = np.array(
        [s.meta.get("current_state") or [0.0] * 5 for s in samples], dtype=np.float64
    ).reshape(n, 5)
    return {
        "settings": settings,
        "ids": [s.id for s in samples],
        "query_ids": query_ids,
        "gt": gt,
        "pred": pred,
        "valid": valid,
        "asked": asked,
        "failure": failure,
        "state_style": own,
        "current": current,
        "agents": [list(s.meta.get("agents") or []) for s in samples],
    }


# --------------------------------------------------------------------------- metrics
def _finite(x: Any) -> Any:
    """JSON-safe copy: NaN/inf floats → None, numpy scalars → Python."""
    if isinstance(x, dict):
        return {str(k): _finite(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_finite(v) for v in x]
    if isinstance(x, np.ndarray):
        return _finite(x.tolist())
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, float | np.floating):
        return float(x) if math.isfinite(x) else None
    return x


def _block(per_sample: dict[str, np.ndarray], valid: np.ndarray, seconds: np.ndarray) -> dict:
    """Aggregates and both score forms of one subset."""
    agg = aggregate(per_sample, valid, seconds)
    n_gen = int(valid.sum())
    scores = sample_scores(per_sample, valid)
    agg["score"] = mean_score(per_sample, valid) if valid.size else float("nan")
    agg["score_generated"] = float(scores[valid].mean()) if n_gen else float("nan")
    agg["score_table"] = table_score(agg, over="all") if valid.size else float("nan")
    agg["score_table_generated"] = table_score(agg, over="generated") if n_gen else float("nan")
    return agg


def compute_metrics(
    run: dict[str, Any], style_filters: str | os.PathLike[str] | None = None
) -> dict[str, Any]:
    """Everything ``metrics.json`` holds, from ``load_run``'s output (no file written);
    ``style_filters``: a ``style_filters.json`` to use instead of the export's own."""
    valid, pred, gt = run["valid"], run["pred"], run["gt"]
    per_sample = per_sample_metrics(pred, gt, valid, run["current"])
    scores = sample_scores(per_sample, valid)
    styles = np.asarray(run["styles"], dtype=object)
    overall = _block(per_sample, valid, run["seconds"])

    def blocks(labels: np.ndarray, order: Sequence[str]) -> dict[str, dict]:
        return {
            g: _block({k: v[labels == g] for k, v in per_sample.items()},
                      valid[labels == g], run["seconds"][labels == g])
            for g in order
        }  # fmt: skip

    per_style = blocks(
        styles,
        [x for x in STYLES if x in set(run["styles"])] + sorted(set(run["styles"]) - set(STYLES)),
    )
    per_source = {}
    if run.get("sources") is not None:  # traffic sources, the most samples first
        per_source = blocks(
            np.asarray(run["sources"], dtype=object),
            [src for src, _ in Counter(run["sources"]).most_common()],
        )
    secs = run["seconds"][~np.isnan(run["seconds"])]
    timing = {
        "mean_s": float(secs.mean()) if secs.size else float("nan"),
        "median_s": float(np.median(secs)) if secs.size else float("nan"),
        "total_s": float(secs.sum()) if secs.size else 0.0,
        "n_timed": int(secs.size),
        "generation_rate": overall["generation_rate"],
    }
    failures = Counter(f for f in run["failure"] if f is not None)
    out: dict[str, Any] = {
        "version": METRICS_VERSION,
        "model": run["model"],
        "run_dir": str(run["run_dir"]),
        "export_dir": str(run["export_dir"]),
        "split": run["split"],
        "horizon": run["horizon"],
        "run_meta": run["meta"],
        "counts": {
            "samples": int(valid.size),
            "predictions": int(run["present"].sum()),
            "generated": int(valid.sum()),
            "missing": int(failures.get("missing", 0)),
            "bad_lines": int(run["n_bad_lines"]),
            "unknown_ids": len(run["unknown_ids"]),
            "failures": dict(sorted(failures.items())),
        },
        "overall": overall,
        "per_style": per_style,
        "per_source": per_source,
        "timing": timing,
        "notes": {
            "generated": "ade, fde, kce, mae_v, mae_heading, psr, mr: means over generated samples",
            "all": "psr_all, mr_all: over all samples of the split, a failure (including a "
            "missing prediction line) counting as PSR 0 / MR 1",
            "score": "per-sample S_final averaged over all samples (failures and missing "
            "lines score 0)",
            "score_generated": "per-sample S_final averaged over generated samples",
            "score_table": "formula on aggregates (PSR_all/MR_all, the rest over generated)",
            "score_table_generated": "formula on aggregates over generated samples only",
        },
        "per_sample": {
            "ids": run["ids"],
            "styles": run["styles"],
            "valid": valid.tolist(),
            "failure": run["failure"],
            "score": scores.tolist(),
            **{k: per_sample[k].tolist() for k in METRIC_KEYS},
        },
    }
    adherence = compute_adherence(run, style_filters)
    if adherence is not None:
        out["adherence"] = adherence
    response = compute_command_response(run)
    if response is not None:
        out["command_response"] = response
    return out


def _response_block(
    cf: dict[str, Any], pred: np.ndarray, valid: np.ndarray, asked: np.ndarray
) -> dict[str, Any]:
    """Command response, effect sizes, identification and the factual / counterfactual Scores
    of answers (S, K, T, 5) to every style's command on the queried states."""
    out = response_metrics(pred, cf["gt"], valid, asked, cf["agents"])
    n, k = asked.shape
    own = np.zeros((n, k), dtype=bool)
    own[np.arange(n), cf["state_style"]] = True
    ok = valid & asked
    per_sample = per_sample_metrics(
        np.where(ok[..., None, None], pred, 0.0),
        np.where(asked[..., None, None], cf["gt"], 0.0),
        ok,
        cf["current"][:, None, :],
    )
    for name, mask in (("factual", own & asked), ("counterfactual", ~own & asked)):
        block = _block(
            {m: v[mask] for m, v in per_sample.items()}, ok[mask], np.full(mask.sum(), np.nan)
        )
        out[name] = {
            key: block[key]
            for key in ("score", "score_table", "psr_all", "mr_all", "ade", "fde", "kce")
        } | {"queries": int(mask.sum()), "answered": int(ok[mask].sum())}
    return out


def compute_command_response(run: dict[str, Any]) -> dict[str, Any] | None:
    """The command-response block of ``metrics.json`` (``eval.command_response``), or None when
    the run asked no counterfactual queries: the model's numbers, the references' (``oracle``,
    ``rollout_style``) and per-state failure counts."""
    cf = run["counterfactual"]
    if not cf["ids"]:
        return None
    model = _response_block(cf, cf["pred"], cf["valid"], cf["asked"])
    references = {
        name: _response_block(cf, pred, valid, cf["asked"])
        for name, (pred, valid) in reference_answers(
            cf["gt"], cf["asked"], cf["state_style"]
        ).items()
    }
    failures = Counter(
        f for row, asked in zip(cf["failure"], cf["asked"], strict=True)
        for f, a in zip(row, asked, strict=True) if a and f is not None
    )  # fmt: skip
    return {
        "settings": cf["settings"],
        "states": len(cf["ids"]),
        "queries": int(cf["asked"].sum()),
        "failures": dict(sorted(failures.items())),
        "model": model,
        "references": references,
        "note": "queries = every style's command on each queried state (the factual one "
        "included); rates over all cases, a failed answer disagreeing; references computed "
        "from the planner's futures with the same functions (docs/evaluation.md)",
    }


def compute_adherence(
    run: dict[str, Any], style_filters: str | os.PathLike[str] | None = None
) -> dict[str, Any] | None:
    """Style adherence of the predictions and of the ground truth (the ceiling) under
    ``style_filters`` (default: the export's ``style_filters.json``), and the style contrast;
    None for an empty split. Without filters (an export with no training split) the contrast,
    which needs none, is still computed and ``unavailable`` says why adherence is not."""
    from stylevla.eval.adherence import scene_contrast, style_adherence

    if not run["ids"]:
        return None
    path = Path(style_filters) if style_filters else Path(run["export_dir"]) / STYLE_FILTERS_NAME
    if style_filters and not path.is_file():
        raise FileNotFoundError(f"style filters {path} not found")
    model: dict[str, Any] = {}
    truth: dict[str, Any] = {}
    unavailable = None
    if path.exists():
        filters, threshold = load_filters(path)
        model = style_adherence(run["pred"], run["valid"], run["styles"], filters, threshold)
        truth = style_adherence(
            run["gt"], np.ones(len(run["ids"]), dtype=bool), run["styles"], filters, threshold
        )
    else:
        unavailable = (
            f"no {STYLE_FILTERS_NAME} in {run['export_dir']} (it is written from the training "
            f"split, which this export does not have): pass --style-filters "
            f"OTHER_EXPORT/{STYLE_FILTERS_NAME} of an export with one"
        )
    metas = [r.get("meta", {}) for r in run["records"]]
    contrast = scene_contrast(
        run["pred"],
        run["valid"],
        run["styles"],
        [m.get("style_futures") or {} for m in metas],
        [m.get("agents") or [] for m in metas],
    )
    per_sample = {
        "conformance": model.pop("conformance", None),
        "assigned": model.pop("assigned", None),
        "gt_conformance": truth.pop("conformance", None),
        "gt_assigned": truth.pop("assigned", None),
    }
    return {
        "style_filters": None if unavailable else str(path),
        "unavailable": unavailable,
        "model": model,
        "ground_truth": truth,
        "contrast": contrast,
        "ground_truth_contrast_cases": contrast["overall"]["cases"],
        "per_sample": per_sample,
        "note": "predictions and the training ground truths of the filters are both featurised "
        "at 2 Hz; the ground truth rows are the ceiling (for contrast the ground truth agrees "
        "with itself in every case)",
    }


def evaluate_run(
    run_dir: str | os.PathLike[str],
    export_dir: str | os.PathLike[str] | None = None,
    figures: bool = True,
    style_filters: str | os.PathLike[str] | None = None,
) -> dict[str, Any]:
    """Evaluate ``run_dir``: write ``metrics.json`` (atomic), ``report.md`` and ``figures/``.

    ``export_dir`` defaults to the run's ``meta.json`` ``export_dir``. Returns the metrics dict
    as written (NaN as None). Samples of the split without a prediction line count as failures
    in the all-samples numbers (``counts.missing``). ``style_filters``: the filters of another
    export for an export without ``style_filters.json`` (``compute_adherence``).
    """
    from stylevla.eval.plots import figures_for_runs

    run = load_run(run_dir, export_dir)
    metrics = _finite(compute_metrics(run, style_filters))
    run_dir = Path(run_dir)
    fig_paths: list[Path] = []
    if figures:
        fig_paths = figures_for_runs([run], run["export_dir"], run_dir / FIGURES_DIR, [metrics])
    metrics["figures"] = [str(p.relative_to(run_dir)) for p in fig_paths]
    atomic_write_json(run_dir / METRICS_NAME, metrics)
    write_run_report(run_dir, metrics)
    return metrics


# --------------------------------------------------------------------------- comparison
def _load_metrics(run_dir: Path) -> dict[str, Any]:
    path = run_dir / METRICS_NAME
    if not path.exists():
        return evaluate_run(run_dir)
    return json.loads(path.read_text(encoding="utf-8"))


def compare_runs(
    run_dirs: Sequence[str | os.PathLike[str]], out_dir: str | os.PathLike[str]
) -> Path:
    """Side-by-side report of runs (``stylevla report``): ``report.md``, ``comparison.csv``,
    ``comparison.json`` and ``figures/`` in ``out_dir``, one row per run (model name from its
    meta). Runs without a ``metrics.json`` are evaluated first. Returns the path of
    ``report.md``."""
    from stylevla.eval.plots import figures_for_runs

    out_dir = Path(out_dir)
    dirs = [Path(d) for d in run_dirs]
    all_metrics = [_load_metrics(d) for d in dirs]
    names = run_names(
        [str(m.get("model") or d.name) for m, d in zip(all_metrics, dirs, strict=True)], dirs
    )
    runs, run_metrics = [], []
    for d, n, m in zip(dirs, names, all_metrics, strict=True):
        try:
            run = load_run(d)
        except (OSError, ValueError):
            continue
        run["model"] = n
        runs.append(run)
        run_metrics.append(m)
    fig_paths: list[Path] = []
    if runs:
        fig_paths = figures_for_runs(
            runs, runs[0]["export_dir"], out_dir / FIGURES_DIR, run_metrics
        )
    return write_comparison(out_dir, names, dirs, all_metrics, fig_paths)
