"""Resumable prediction runs: ask a runner for every sample and append the raw answers.

Design: ``RUN_DIR/predictions.jsonl`` gets one JSON line per answered sample (raw text and the
parse: ``ok``, ``states``, ``failure``, ``detail``; plus ``seconds``, ``attempts``, ``error``),
written under a lock and flushed per line, so a killed run loses at most the line being written.
A rerun skips the ids already present with a non-error outcome (a parse failure is an outcome;
a runner error is not and is asked again); a torn last line is dropped. When an id appears more
than once, the last line wins (``load_predictions``). ``seconds`` is the wall time around the
runner's ``predict`` call, the same for every runner (retries and rate-limit waits included).
``meta.json`` records the model, its settings (never a secret: known secret values are also
redacted from every error text), the export, split, horizon and package versions.
``rescore_predictions`` re-parses the raw texts without asking the model (``stylevla eval --rescore``).

Counterfactual queries (``eval.counterfactual``): with ``counterfactual`` other than ``none``,
each queried state is also asked with the other styles' commands; those lines (id
``{sample_id}@{style}``) go into the same file under the same resume rule, right behind their
factual sample so that ``concurrency`` threads ask one state's five questions together.
``meta.json`` records the mode, limit and seed, from which the evaluation recomputes the expected
queries. ``on_plan`` hears how many requests a run will make before the first one is sent.
An ``EndpointError`` of a runner (the endpoint failed, not the model: 401/403/404, unreachable,
timeouts) writes no line, so it is never scored and a rerun asks that sample again; a fatal one
stops the run at once, ``MAX_ENDPOINT_ERRORS_IN_A_ROW`` others in a row stop it too, and a run
that saw any raises ``EndpointError`` at its end (the answered lines are kept).
"""

from __future__ import annotations

import json
import os
import platform
import threading
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path
from typing import Any

from stylevla.dataset.store import atomic_write_json
from stylevla.eval.counterfactual import (
    DEFAULT_MODE,
    DISTINCT_ADE_M,
    check_mode,
    counterfactual_queries,
    interleave,
    split_query_id,
)
from stylevla.eval.parse import parse_answer
from stylevla.eval.runners.base import Runner
from stylevla.eval.runners.openai_runner import EndpointError
from stylevla.eval.samples import EvalSample, load_samples
from stylevla.export.llava import read_export_meta

PREDICTIONS_NAME = "predictions.jsonl"
META_NAME = "meta.json"
#: ``failure`` of a line whose runner raised (retried on rerun).
ERROR = "error"
#: Endpoint errors (after the runner's own retries) in a row that stop a run.
MAX_ENDPOINT_ERRORS_IN_A_ROW = 3
_PACKAGES = ("stylevla", "numpy", "openai", "torch", "transformers", "peft", "fastapi")

ProgressFn = Callable[[int, int, dict[str, Any]], None]
PlanFn = Callable[[dict[str, int]], None]


def _now() -> str:
    return datetime.now(UTC).isoformat(timespec="seconds")


def package_versions() -> dict[str, str | None]:
    """Installed versions of the packages that shape a run (``None`` if not installed)."""
    out: dict[str, str | None] = {"python": platform.python_version()}
    for name in _PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def _redact(text: str | None, secrets: list[str]) -> str | None:
    if text is None:
        return None
    for secret in secrets:
        if secret:
            text = text.replace(secret, "***")
    return text


def read_prediction_file(path: str | os.PathLike[str]) -> tuple[list[dict[str, Any]], int]:
    """``(lines, skipped)``: the complete JSON lines of a predictions file in order, and how
    many were skipped — a torn last line (the run was killed while writing it) or a line that
    does not decode to an object with an ``id``. The one reader of ``predictions.jsonl``."""
    path = Path(path)
    if not path.is_file():
        return [], 0
    out, skipped = [], 0
    with open(path, encoding="utf-8") as fh:
        for line in fh:
            if not line.endswith("\n"):
                skipped += 1  # a torn last line
                break
            if not line.strip():
                continue
            try:
                rec = json.loads(line)
            except json.JSONDecodeError:
                skipped += 1
                continue
            if isinstance(rec, dict) and "id" in rec:
                out.append(rec)
            else:
                skipped += 1
    return out, skipped


def read_prediction_lines(path: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """The complete JSON lines of a predictions file, in order (torn or corrupt lines skipped)."""
    return read_prediction_file(path)[0]


def load_predictions(run_dir: str | os.PathLike[str]) -> dict[str, dict[str, Any]]:
    """``RUN_DIR/predictions.jsonl`` as ``{id: record}``, the last line per id winning."""
    return {rec["id"]: rec for rec in read_prediction_lines(Path(run_dir) / PREDICTIONS_NAME)}


def _compact(path: Path) -> dict[str, dict[str, Any]]:
    """Rewrite the predictions file without torn/corrupt lines (atomically) and return the
    records by id; nothing is written if the file is already clean."""
    records = read_prediction_lines(path)
    if path.is_file():
        clean = "".join(json.dumps(r, ensure_ascii=False) + "\n" for r in records)
        if path.read_text(encoding="utf-8") != clean:
            tmp = path.with_name(f".{path.name}.tmp")
            tmp.write_text(clean, encoding="utf-8")
            os.replace(tmp, path)
    return {r["id"]: r for r in records}


def parse_record(raw: str | None, horizon: float) -> dict[str, Any]:
    """The parse fields of a line (``ok``, ``states``, ``failure``, ``detail``) for ``raw``."""
    if raw is None:
        return {"ok": False, "states": None, "failure": ERROR, "detail": "the runner raised"}
    res = parse_answer(raw, horizon_s=horizon)
    return {
        "ok": res.ok,
        "states": res.states.tolist() if res.states is not None else None,
        "failure": res.failure,
        "detail": res.detail,
    }


def _predict_one(runner: Runner, sample: EvalSample) -> dict[str, Any]:
    raw: str | None = None
    error: str | None = None
    start = time.perf_counter()
    try:
        raw = runner.predict(sample)
        if not isinstance(raw, str):
            raise TypeError(f"runner returned {type(raw).__name__}, not text")
    except EndpointError:
        raise  # the endpoint's failure, not an answer: no line (run_predictions)
    except Exception as exc:
        raw, error = None, f"{type(exc).__name__}: {exc}"[:2000]
    seconds = time.perf_counter() - start
    secrets = runner.secrets()
    rec: dict[str, Any] = {
        "id": sample.id,
        "style": sample.meta.get("style"),
        "scenario_id": sample.meta.get("scenario_id"),
        "counterfactual": bool(sample.meta.get("counterfactual")),
        "model": runner.name,
        "raw": _redact(raw, secrets),
    }
    rec.update(parse_record(raw, sample.horizon))
    if error is not None:
        rec["detail"] = _redact(error, secrets)
    rec.update(
        seconds=round(seconds, 6),
        attempts=runner.last_attempts(),
        error=_redact(error, secrets),
    )
    return rec


def _horizon(samples: list[EvalSample]) -> float | list[float] | None:
    hs = sorted({s.horizon for s in samples})
    return hs[0] if len(hs) == 1 else (hs or None)


def run_predictions(
    export_dir: str | os.PathLike[str],
    split: str,
    runner: Runner,
    out_dir: str | os.PathLike[str],
    limit: int | None = None,
    concurrency: int = 1,
    on_progress: ProgressFn | None = None,
    *,
    counterfactual: str = DEFAULT_MODE,
    counterfactual_limit: int | None = None,
    on_plan: PlanFn | None = None,
) -> dict[str, Any]:
    """Predict every sample of ``split`` (the first ``limit``) not yet answered in ``out_dir``,
    and the counterfactual queries of ``counterfactual`` mode (at most ``counterfactual_limit``
    states; ``eval.counterfactual``).

    ``concurrency`` threads call ``runner.predict``; ``on_plan(counts)`` is called once before the
    first request (``factual``, ``counterfactual``, ``states``, ``skipped``, ``requests``);
    ``on_progress(done, total, record)`` after each new line. Returns a summary (counts of
    asked/skipped/ok/failed/errors, factual/counterfactual and the paths). A RUN_DIR belongs to
    one model: a different model name is a ``ValueError``."""
    if concurrency < 1:
        raise ValueError(f"concurrency must be at least 1, got {concurrency}")
    check_mode(counterfactual)
    export_dir, out_dir = Path(export_dir), Path(out_dir)
    factual = load_samples(export_dir, split, limit)
    seed = int((read_export_meta(export_dir).get("settings") or {}).get("seed") or 0)
    queries = counterfactual_queries(factual, counterfactual, counterfactual_limit, seed)
    samples = interleave(factual, queries)
    out_dir.mkdir(parents=True, exist_ok=True)
    meta_path = out_dir / META_NAME
    old_meta: dict[str, Any] = {}
    if meta_path.is_file():
        old_meta = json.loads(meta_path.read_text(encoding="utf-8"))
        if old_meta.get("model") not in (None, runner.name):
            raise ValueError(
                f"{out_dir} holds predictions of {old_meta.get('model')!r}, not {runner.name!r}; "
                f"use another RUN_DIR"
            )
    pred_path = out_dir / PREDICTIONS_NAME
    done = {i for i, r in _compact(pred_path).items() if r.get("failure") != ERROR}
    todo = [s for s in samples if s.id not in done]
    n_states = len({q.meta["factual_id"] for q in queries})
    if on_plan is not None:
        on_plan(
            {
                "factual": len(factual),
                "counterfactual": len(queries),
                "states": n_states,
                "skipped": len(samples) - len(todo),
                "requests": len(todo),
            }
        )
    started = _now()
    meta: dict[str, Any] = {
        "model": runner.name,
        "settings": runner.settings,
        "export_dir": str(export_dir.resolve()),
        "split": split,
        "horizon": _horizon(factual),
        "n": len(factual),
        "limit": limit,
        "counterfactual": {
            "mode": counterfactual,
            "limit": counterfactual_limit,
            "seed": seed,
            "distinct_ade_m": DISTINCT_ADE_M,
            "states": n_states,
            "queries": len(queries),
        },
        "concurrency": concurrency,
        "latency": "wall time around Runner.predict (retries and rate-limit waits included)",
        "started": old_meta.get("started", started),
        "finished": None,
        "sessions": [*old_meta.get("sessions", []), {"started": started, "asked": len(todo)}],
        "versions": package_versions(),
    }
    atomic_write_json(meta_path, meta)

    lock = threading.Lock()
    counts = {"ok": 0, "failed": 0, "errors": 0}
    progress = {"done": 0}
    endpoint: dict[str, Any] = {"in_a_row": 0, "total": 0, "last": None, "stop": False}
    with open(pred_path, "a", encoding="utf-8") as fh:

        def work(sample: EvalSample) -> None:
            if endpoint["stop"]:
                return
            try:
                rec = _predict_one(runner, sample)
            except EndpointError as exc:
                with lock:
                    endpoint["in_a_row"] += 1
                    endpoint["total"] += 1
                    endpoint["last"] = exc
                    if exc.fatal or endpoint["in_a_row"] >= MAX_ENDPOINT_ERRORS_IN_A_ROW:
                        endpoint["stop"] = True
                return
            line = json.dumps(rec, ensure_ascii=False) + "\n"
            with lock:
                endpoint["in_a_row"] = 0
                fh.write(line)
                fh.flush()
                key = "ok" if rec["ok"] else ("errors" if rec["failure"] == ERROR else "failed")
                counts[key] += 1
                progress["done"] += 1
                n_done = progress["done"]
            if on_progress is not None:
                on_progress(n_done, len(todo), rec)

        if concurrency == 1:
            for sample in todo:
                work(sample)
        else:
            with ThreadPoolExecutor(max_workers=concurrency) as pool:
                for future in [pool.submit(work, s) for s in todo]:
                    future.result()
    if endpoint["last"] is not None:
        _stop_on_endpoint_error(meta, meta_path, endpoint, counts, len(todo), pred_path, runner)
    meta["finished"] = _now()
    meta["sessions"][-1]["finished"] = meta["finished"]
    atomic_write_json(meta_path, meta)
    return {
        "run_dir": str(out_dir),
        "predictions": str(pred_path),
        "n": len(factual),
        "counterfactual": len(queries),
        "asked": len(todo),
        "skipped": len(samples) - len(todo),
        **counts,
    }


def _stop_on_endpoint_error(
    meta: dict[str, Any],
    meta_path: Path,
    endpoint: dict[str, Any],
    counts: dict[str, int],
    n_todo: int,
    pred_path: Path,
    runner: Runner,
) -> None:
    """Record in ``meta.json`` why the session ended early and raise ``EndpointError``."""
    last: EndpointError = endpoint["last"]
    answered = counts["ok"] + counts["failed"] + counts["errors"]
    if last.fatal:
        why = "stopped at once"
    elif endpoint["stop"]:
        why = f"stopped after {MAX_ENDPOINT_ERRORS_IN_A_ROW} endpoint errors in a row"
    else:
        why = f"{endpoint['total']} sample(s) got no answer"
    message = _redact(
        f"{last} — {why}; {answered} of {n_todo} samples answered this session, kept in "
        f"{pred_path}; the rest were not scored: rerun the same command to ask them",
        runner.secrets(),
    )
    meta["sessions"][-1].update(stopped=_now(), endpoint_error=message)
    atomic_write_json(meta_path, meta)
    raise EndpointError(message, fatal=last.fatal, status=last.status) from last


def rescore_predictions(
    run_dir: str | os.PathLike[str], export_dir: str | os.PathLike[str], split: str
) -> int:
    """Re-parse every line's raw text (e.g. after a parser change) without asking the model;
    rewrites ``predictions.jsonl`` atomically (last line per id kept). Returns the line count."""
    path = Path(run_dir) / PREDICTIONS_NAME
    horizons = {s.id: s.horizon for s in load_samples(export_dir, split)}
    records = list(load_predictions(run_dir).values())
    for rec in records:
        base, _ = split_query_id(rec["id"])  # a counterfactual query has its state's horizon
        if rec.get("failure") != ERROR and base in horizons:
            rec.update(parse_record(rec.get("raw"), horizons[base]))
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(
        "".join(json.dumps(r, ensure_ascii=False) + "\n" for r in records), encoding="utf-8"
    )
    os.replace(tmp, path)
    return len(records)
