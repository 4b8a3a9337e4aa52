"""An evaluation run (RUN_DIR) as the viewer reads it: answers, per-sample numbers, report.

Design: the run is joined with its export by the evaluation's own loader
(``eval.evaluate.load_run``: the split's samples, the factual answers and the counterfactual
``{id}@{style}`` answers as aligned arrays), and every number is computed by the functions that
wrote ``metrics.json`` — ``eval.metrics.per_sample_metrics`` and ``eval.score.sample_scores``
for each answer against the requested style's planner future, ``eval.command_response`` for
the per-state command disagreement (1 − the state's command response: the share of its cases,
over style pairs and features where the planner's futures differ, where the answers do not move
the planner's way). So the factual numbers equal ``metrics.json``'s ``per_sample`` block, and
the counterfactual ones are what its ``command_response`` block aggregates. The metrics of
``metrics.json`` are shown as written; while the run is still going (no ``metrics.json`` yet,
a torn last line in ``predictions.jsonl``: ``eval.run``'s reader drops it) the page shows what
the lines say. Everything is cached by the files' (size, mtime) and recomputed when they
change. Without its export (moved, not given) the run still shows its report, metrics and raw
answers; the reason is in ``problems``. Nothing is written.
"""

from __future__ import annotations

import math
import os
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from stylevla.eval.counterfactual import split_query_id
from stylevla.eval.evaluate import FIGURES_DIR, METRICS_NAME, load_run, read_predictions
from stylevla.eval.metrics import METRIC_KEYS, per_sample_metrics
from stylevla.eval.report import REPORT_NAME
from stylevla.eval.run import META_NAME, PREDICTIONS_NAME
from stylevla.eval.score import sample_scores
from stylevla.export.llava import llava_path
from stylevla.styles import STYLES
from stylevla.view.files import read_json, stat_key
from stylevla.view.markdown import markdown_tables

#: Per-answer numbers, in table order.
ANSWER_KEYS: tuple[str, ...] = ("score", *METRIC_KEYS)


def _num(x: Any) -> float | None:
    """A JSON-safe float (None for NaN, inf and non-numbers)."""
    try:
        v = float(x)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


@dataclass
class RunData:
    """What the page shows of a run, computed once per change of its files."""

    samples: list[dict[str, Any]] = field(default_factory=list)  #: the per-sample table rows
    answers: dict[str, list[dict[str, Any]]] = field(default_factory=dict)  #: by sample id
    problems: list[str] = field(default_factory=list)


class RunReader:
    """Read-only access to one RUN_DIR (module docstring)."""

    def __init__(self, run_dir: str | os.PathLike[str], export_dir: Path | None = None) -> None:
        self.root = Path(run_dir)
        self.export_dir = export_dir
        self._cache: tuple[tuple, RunData] | None = None
        self._lock = threading.Lock()

    def meta(self) -> dict[str, Any]:
        return read_json(self.root / META_NAME)

    def metrics(self) -> dict[str, Any]:
        """``metrics.json`` as written (``{}`` before the run is evaluated)."""
        return read_json(self.root / METRICS_NAME)

    @property
    def model(self) -> str:
        return str(self.metrics().get("model") or self.meta().get("model") or self.root.name)

    @property
    def split(self) -> str:
        return str(self.meta().get("split") or self.metrics().get("split") or "test")

    def report_tables(self) -> list[dict[str, Any]]:
        """The tables of ``report.md`` (``view.markdown``), ``[]`` without a report."""
        try:
            text = (self.root / REPORT_NAME).read_text(encoding="utf-8")
        except OSError:
            return []
        return markdown_tables(text)

    def figures(self) -> list[str]:
        """Paths (relative to the run) of the run's figures, as ``metrics.json`` lists them,
        else every PNG under ``figures/``."""
        listed = [str(f) for f in self.metrics().get("figures") or [] if isinstance(f, str)]
        if listed:
            return [f for f in listed if (self.root / f).is_file()]
        folder = self.root / FIGURES_DIR
        return (
            sorted(f"{FIGURES_DIR}/{p.name}" for p in folder.glob("*.png"))
            if folder.is_dir()
            else []
        )

    # ------------------------------------------------------------------ answers and numbers
    def data(self) -> RunData:
        """The per-sample table and every answer (cached until the run's files change)."""
        files = [self.root / PREDICTIONS_NAME, self.root / META_NAME, self.root / METRICS_NAME]
        if self.export_dir is not None:
            files.append(llava_path(self.export_dir, self.split))
        key = tuple(stat_key(p) for p in files)
        with self._lock:
            if self._cache is None or self._cache[0] != key:
                self._cache = (key, self._compute())
            return self._cache[1]

    def _compute(self) -> RunData:
        lines, bad = read_predictions(self.root / PREDICTIONS_NAME)
        data = RunData()
        if bad:
            data.problems.append(
                f"{PREDICTIONS_NAME}: {bad} line(s) skipped (a torn last line or a line that "
                "does not decode)"
            )
        run = None
        if self.export_dir is None:
            data.problems.append(
                "no export to score against (meta.json names none that exists): answers "
                "shown as written, numbers from metrics.json only"
            )
        else:
            try:
                run = load_run(self.root, self.export_dir)
            except (OSError, ValueError, KeyError) as exc:
                data.problems.append(f"could not join the run with its export: {exc}")
        if run is not None:
            self._from_run(run, lines, data)
        else:
            self._from_lines(lines, data)
        self._merge_metrics_json(data)
        return data

    @staticmethod
    def _answer(line: dict[str, Any] | None, style: str, counterfactual: bool) -> dict[str, Any]:
        line = line or {}
        return {
            "style": style,
            "counterfactual": counterfactual,
            "present": bool(line),
            "ok": bool(line.get("ok")),
            "failure": line.get("failure") if line else "missing",
            "detail": str(line.get("detail") or ""),
            "raw": line.get("raw"),
            "states": line.get("states") if line.get("ok") else None,
            "seconds": _num(line.get("seconds")),
            "metrics": {},
        }

    def _from_run(self, run: dict[str, Any], lines: dict[str, Any], data: RunData) -> None:
        per = per_sample_metrics(run["pred"], run["gt"], run["valid"], run["current"])
        scores = sample_scores(per, run["valid"])
        for i, sid in enumerate(run["ids"]):
            style = run["styles"][i]
            ans = self._answer(lines.get(sid), style, False)
            ans["failure"] = run["failure"][i]
            ans["metrics"] = {"score": _num(scores[i])} | {k: _num(per[k][i]) for k in METRIC_KEYS}
            data.answers[sid] = [ans]
            data.samples.append(
                {
                    "id": sid,
                    "style": style,
                    "failure": run["failure"][i],
                    **ans["metrics"],
                    "disagreement": None,
                }
            )
        cf = run["counterfactual"]
        if not cf["ids"]:
            return
        ok = cf["valid"] & cf["asked"]
        per_cf = per_sample_metrics(
            np.where(ok[..., None, None], cf["pred"], 0.0),
            np.where(cf["asked"][..., None, None], cf["gt"], 0.0),
            ok,
            cf["current"][:, None, :],
        )
        scores_cf = sample_scores(per_cf, ok)
        disagreement = state_disagreement(cf)
        row_of = {r["id"]: r for r in data.samples}
        for s, sid in enumerate(cf["ids"]):
            own = int(cf["state_style"][s])
            answers = data.answers.setdefault(sid, [])
            for j, style in enumerate(STYLES):
                if j == own or not cf["asked"][s, j]:
                    continue
                ans = self._answer(lines.get(f"{sid}@{style}"), style, True)
                ans["failure"] = cf["failure"][s][j]
                ans["metrics"] = {"score": _num(scores_cf[s, j])} | {
                    k: _num(per_cf[k][s, j]) for k in METRIC_KEYS
                }
                answers.append(ans)
            if sid in row_of:
                row_of[sid]["disagreement"] = _num(disagreement[s])

    def _from_lines(self, lines: dict[str, Any], data: RunData) -> None:
        for qid, line in lines.items():
            sid, style = split_query_id(qid)
            ans = self._answer(line, style or str(line.get("style") or ""), style is not None)
            data.answers.setdefault(sid, []).append(ans)
            if style is None:
                data.samples.append(
                    {
                        "id": sid,
                        "style": ans["style"],
                        "failure": ans["failure"],
                        **dict.fromkeys(ANSWER_KEYS),
                        "disagreement": None,
                    }
                )
        for answers in data.answers.values():
            answers.sort(key=lambda a: (a["counterfactual"], _style_rank(a["style"])))

    def _merge_metrics_json(self, data: RunData) -> None:
        """Where ``metrics.json`` has a per-sample block, its numbers are the factual ones shown
        (they are the run's record); a computed value that differs is a problem to report."""
        block = self.metrics().get("per_sample") or {}
        ids = block.get("ids") or []
        if not ids:
            return
        rows = {r["id"]: r for r in data.samples}
        mismatched = 0
        for i, sid in enumerate(ids):
            written = {k: _num((block.get(k) or [None] * len(ids))[i]) for k in ANSWER_KEYS}
            row = rows.get(sid)
            if row is None:
                row = {"id": sid, "style": (block.get("styles") or [None] * len(ids))[i],
                       "failure": (block.get("failure") or [None] * len(ids))[i],
                       "disagreement": None}  # fmt: skip
                data.samples.append(row)
            elif any(not _close(row.get(k), v) for k, v in written.items()):
                mismatched += 1
            row.update(written)
            for ans in data.answers.get(sid, [])[:1]:
                if not ans["counterfactual"]:
                    ans["metrics"] = dict(written)
        if mismatched:
            data.problems.append(
                f"{mismatched} sample(s) whose numbers in {METRICS_NAME} differ from the "
                "predictions now (the run changed after it was evaluated: rerun stylevla eval)"
            )


def _close(a: float | None, b: float | None) -> bool:
    if a is None or b is None:
        return a is None and b is None
    return math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12)


def _style_rank(style: str) -> int:
    return STYLES.index(style) if style in STYLES else len(STYLES)


def state_disagreement(cf: dict[str, Any]) -> np.ndarray:
    """(S,) 1 − command response of each queried state of ``load_run``'s counterfactual block,
    NaN for a state without a case (no feature on which two planner futures differ)."""
    from stylevla.eval.command_response import command_response, response_features

    valid = cf["valid"] & cf["asked"]
    gt_f = response_features(cf["gt"], cf["agents"])
    pred_f = response_features(np.where(valid[..., None, None], cf["pred"], np.nan), cf["agents"])
    out = np.full(len(cf["ids"]), np.nan)
    for s in range(len(cf["ids"])):
        rate = command_response(pred_f[s : s + 1], gt_f[s : s + 1], valid[s : s + 1])["pooled"][
            "rate"
        ]
        out[s] = 1.0 - rate if math.isfinite(rate) else np.nan
    return out
