"""Reference baselines: ground truth and physics extrapolations of the ego history.

Design: a physics baseline reads what a model reads, the prompt text: the Ego Vehicle History
table (0.5 s at 10 Hz, ego frame, oldest first; the last row is the current state at t = 0) and
the horizon of the answer instruction. So in-process evaluation and ``stylevla serve`` (which only
gets the prompt) give the same answer text, from the same rounded numbers a model sees. It
returns T = horizon / 0.5 s states formatted with ``export.answer.format_answer``:

- constant velocity: v constant, a = 0, heading kept;
- constant acceleration: the current a along the current heading, which is exactly the paper's
  kinematic equation (``kinematics.extrapolate_positions``) chained; the vehicle stops at v = 0
  instead of reversing (a = 0 from then on);
- CTRA: constant turn rate (least-squares slope of the unwrapped history headings) and constant
  acceleration, integrated in small steps; also stops at v = 0.

Ground truth returns the export's answer text (sanity check: score 1.0). Two references for the
command-response test (``eval.counterfactual``, ``eval.command_response``) answer from the
sample's ``meta.style_futures``: ``oracle`` gives the *requested* style's planner future (the
ceiling: command response 100 %, effect size 1; on a counterfactual query it equals ground truth)
and ``rollout-style`` the future of the style whose rollout produced the state, whatever the
command says (a perfect history reader: the oracle's factual Score, command response 0). Served,
these three only have the prompt, so they need the export (``stylevla serve --export-dir``) and
look the prompt text up among its samples and their counterfactual queries.
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from stylevla.eval.counterfactual import counterfactual_queries, state_style, style_futures
from stylevla.eval.runners.base import Runner, last_user_turn
from stylevla.eval.samples import DEFAULT_HORIZON, EvalSample, load_samples
from stylevla.export.answer import format_answer, format_states
from stylevla.export.llava import read_export_meta
from stylevla.export.splits import SPLITS
from stylevla.kinematics import KINEMATIC_DT, extrapolate_positions

_NUM = r"[+-]?(?:\d+\.?\d*|\.\d+)"
#: A history row: six comma-separated numbers (agent rows start with an id and a type word).
_HISTORY_ROW = re.compile(rf"^\s*({_NUM}|n/a)(?:\s*,\s*({_NUM}|n/a)){{5}}\s*$")
_HORIZON_TO = re.compile(rf"to t = ({_NUM}) s")
_N_STATES = re.compile(r"(\d+) future ego states")
#: Integration steps per 0.5 s of the CTRA model.
CTRA_SUBSTEPS = 50


def parse_history(prompt: str) -> np.ndarray:
    """The ego history table of a prompt as (K, 6) ``[t, x, y, v, a, heading]`` (NaN for
    ``n/a``): the first block of consecutive lines with six numbers. ``ValueError`` if none."""
    rows: list[list[float]] = []
    for line in prompt.splitlines():
        if _HISTORY_ROW.match(line):  # float() reads "nan" (and ignores the spaces)
            rows.append(list(map(float, line.replace("n/a", "nan").split(","))))
        elif rows:
            break
    if not rows:
        raise ValueError("the prompt has no ego history table")
    return np.array(rows, dtype=np.float64)


def parse_horizon(prompt: str, default: float | None = None) -> float:
    """The answer horizon asked for in the prompt's answer instruction (``... to t = 3.0 s``,
    else ``N future ego states`` × 0.5 s), else ``default``; ``ValueError`` if neither."""
    m = _HORIZON_TO.search(prompt)
    if m:
        return float(m.group(1))
    m = _N_STATES.search(prompt)
    if m:
        return int(m.group(1)) * KINEMATIC_DT
    if default is None:
        raise ValueError("the prompt does not say the horizon")
    return float(default)


def _current(history: np.ndarray) -> tuple[float, float, float, float, float]:
    """(x, y, v, a, heading) of the last history row; missing a → 0, missing v is an error."""
    x, y, v, a, h = (float(c) for c in history[-1, 1:6])
    if not math.isfinite(v):
        raise ValueError("the current speed is missing from the ego history")
    x, y, h = (c if math.isfinite(c) else 0.0 for c in (x, y, h))
    return x, y, v, a if math.isfinite(a) else 0.0, h


def _wrap(angle: float) -> float:
    """``angle`` wrapped to (−π, π]."""
    w = math.atan2(math.sin(angle), math.cos(angle))
    return math.pi if w == -math.pi else w


def _n_states(horizon: float) -> int:
    n = round(horizon / KINEMATIC_DT)
    if n < 1 or abs(n * KINEMATIC_DT - horizon) > 1e-6:
        raise ValueError(f"horizon must be a positive multiple of {KINEMATIC_DT} s, got {horizon}")
    return n


def constant_velocity(history: np.ndarray, horizon: float) -> np.ndarray:
    """(T, 6) rows ``[t, x, y, v, a, heading]``: the current speed kept along the heading."""
    x, y, v, _, h = _current(history)
    rows = []
    for k in range(1, _n_states(horizon) + 1):
        x, y = extrapolate_positions(x, y, v, 0.0, h)
        rows.append([k * KINEMATIC_DT, x, y, v, 0.0, h])
    return np.array(rows, dtype=np.float64)


def constant_acceleration(history: np.ndarray, horizon: float) -> np.ndarray:
    """(T, 6) rows: the current acceleration along the heading (paper eq.), stopping at v = 0."""
    x, y, v, a, h = _current(history)
    dt = KINEMATIC_DT
    rows = []
    for k in range(1, _n_states(horizon) + 1):
        if v + a * dt >= 0.0:
            x, y = extrapolate_positions(x, y, v, a, h, dt)
            v = v + a * dt
        else:  # it stops within this step: travel v²/(2|a|), then stand
            d = v * v / (2.0 * -a) if a < 0 else 0.0
            x, y = x + d * math.cos(h), y + d * math.sin(h)
            v, a = 0.0, 0.0
        rows.append([k * dt, x, y, v, a, h])
    return np.array(rows, dtype=np.float64)


def fit_yaw_rates(t: np.ndarray, heading: np.ndarray) -> np.ndarray:
    """Least-squares slopes (N,) of unwrapped headings (N, K) over times (N, K), in rad/s.

    NaN entries are left out of a row's fit; a row with fewer than two finite (t, heading)
    pairs, or no spread in t, gets 0. Vectorised over rows so a batch of prompts is fitted in
    one call (the compact model's motion prior); ``fit_yaw_rate`` is the one-history form.
    """
    t = np.atleast_2d(np.asarray(t, dtype=np.float64))
    h = np.atleast_2d(np.asarray(heading, dtype=np.float64))
    ok = np.isfinite(t) & np.isfinite(h)
    if ok.all():
        hh = np.unwrap(h, axis=1)
    else:
        # unwrap over each row's finite headings only: a missing entry repeats the previous
        # finite one (leading ones the first), which adds no jump and is then left out of the fit
        idx = np.maximum.accumulate(np.where(ok, np.arange(h.shape[1]), -1), axis=1)
        idx = np.where(idx < 0, np.argmax(ok, axis=1)[:, None], idx)
        hh = np.unwrap(np.take_along_axis(np.where(ok, h, 0.0), idx, axis=1), axis=1)
    n = ok.sum(axis=1)
    safe_n = np.maximum(n, 1)[:, None]
    t0, h0 = np.where(ok, t, 0.0), np.where(ok, hh, 0.0)
    tc = np.where(ok, t0 - t0.sum(axis=1, keepdims=True) / safe_n, 0.0)
    hc = np.where(ok, h0 - h0.sum(axis=1, keepdims=True) / safe_n, 0.0)
    den = (tc * tc).sum(axis=1)
    good = (n >= 2) & (den > 0)
    return np.where(good, (tc * hc).sum(axis=1) / np.where(good, den, 1.0), 0.0)


def fit_yaw_rate(history: np.ndarray) -> float:
    """Least-squares slope of the unwrapped history headings over t (rad/s); 0 if < 2 rows."""
    return float(fit_yaw_rates(history[None, :, 0], history[None, :, 5])[0])


def ctra(history: np.ndarray, horizon: float) -> np.ndarray:
    """(T, 6) rows: constant turn rate (fitted) and acceleration (current), integrated with
    ``CTRA_SUBSTEPS`` midpoint steps per 0.5 s; stops at v = 0 (turning stops too)."""
    x, y, v, a, h = _current(history)
    omega = fit_yaw_rate(history)
    dt = KINEMATIC_DT / CTRA_SUBSTEPS
    rows = []
    for k in range(1, _n_states(horizon) + 1):
        for _ in range(CTRA_SUBSTEPS):
            if v <= 0.0 and a <= 0.0:
                v, a = 0.0, 0.0
                break
            step = dt
            if v + a * dt < 0.0:  # stops inside this substep
                step = v / -a
            hm = h + 0.5 * omega * step
            d = v * step + 0.5 * a * step * step
            x, y = x + d * math.cos(hm), y + d * math.sin(hm)
            v, h = v + a * step, h + omega * step
            if step < dt:
                v, a = 0.0, 0.0
        rows.append([k * KINEMATIC_DT, x, y, v, a, _wrap(h)])
    return np.array(rows, dtype=np.float64)


PHYSICS: dict[str, Callable[[np.ndarray, float], np.ndarray]] = {
    "constant-velocity": constant_velocity,
    "constant-acceleration": constant_acceleration,
    "ctra": ctra,
}
BASELINES: tuple[str, ...] = ("ground-truth", *PHYSICS, "oracle", "rollout-style")


class PhysicsBaseline(Runner):
    """A physics extrapolation of the prompt's ego history (see the module docstring)."""

    def __init__(self, kind: str) -> None:
        if kind not in PHYSICS:
            raise ValueError(f"unknown physics baseline {kind!r}; one of {', '.join(PHYSICS)}")
        super().__init__(f"baseline:{kind}", {"kind": kind, "source": "prompt ego history"})
        self._fn = PHYSICS[kind]

    def answer(self, prompt: str, horizon: float | None = None) -> str:
        """The answer text for ``prompt`` (horizon from the prompt unless given)."""
        horizon = parse_horizon(prompt, DEFAULT_HORIZON) if horizon is None else horizon
        return format_answer(self._fn(parse_history(prompt), float(horizon)))

    def predict(self, sample: EvalSample) -> str:
        return self.answer(sample.prompt, parse_horizon(sample.prompt, sample.horizon))

    def predict_messages(self, messages: list[dict[str, Any]]) -> str:
        prompt, _ = last_user_turn(messages)
        return self.answer(prompt)


#: Baselines that answer from the export's planner futures instead of the prompt.
EXPORT_ANSWERS: tuple[str, ...] = ("ground-truth", "oracle", "rollout-style")


def _export_answer(kind: str, sample: EvalSample) -> str:
    """The answer text of ``kind`` (one of ``EXPORT_ANSWERS``) for ``sample``."""
    if kind == "ground-truth":
        return sample.answer
    style = sample.meta.get("style") if kind == "oracle" else state_style(sample.meta)
    futures = style_futures(sample.meta)
    if style not in futures:
        raise ValueError(f"sample {sample.id} has no {style} future in its meta")
    return format_states(futures[style])


class ExportAnswerBaseline(Runner):
    """Answers from the export (``EXPORT_ANSWERS``): in-process from the sample, served by looking
    the prompt text up among the export's samples (all splits) and their counterfactual queries
    (the export's seed, every style), given at construction."""

    def __init__(self, kind: str, export_dir: str | os.PathLike[str] | None = None) -> None:
        if kind not in EXPORT_ANSWERS:
            raise ValueError(
                f"unknown export baseline {kind!r}; one of {', '.join(EXPORT_ANSWERS)}"
            )
        super().__init__(f"baseline:{kind}", {"kind": kind})
        self.kind = kind
        self._by_prompt: dict[str, EvalSample] = {}
        if export_dir is not None:
            export_dir = Path(export_dir)
            seed = int((read_export_meta(export_dir).get("settings") or {}).get("seed") or 0)
            for split in SPLITS:
                try:
                    samples = load_samples(export_dir, split)
                except FileNotFoundError:
                    continue
                queries = counterfactual_queries(samples, "all", seed=seed)
                self._by_prompt.update({s.prompt: s for s in [*samples, *queries]})

    def predict(self, sample: EvalSample) -> str:
        return _export_answer(self.kind, sample)

    def predict_messages(self, messages: list[dict[str, Any]]) -> str:
        prompt, _ = last_user_turn(messages)
        if not self._by_prompt:
            raise ValueError(
                f"{self.name} needs the export to answer served requests "
                "(start the server with --export-dir)"
            )
        try:
            return _export_answer(self.kind, self._by_prompt[prompt])
        except KeyError:
            raise ValueError("the prompt is not a sample of the export") from None


def make_baseline(
    name: str, export_dir: str | os.PathLike[str] | None = None, **settings: Any
) -> Runner:
    """The baseline called ``name`` (one of ``BASELINES``); baselines take no settings."""
    if settings:
        raise TypeError(f"baselines take no settings, got {sorted(settings)}")
    if name in EXPORT_ANSWERS:
        return ExportAnswerBaseline(name, export_dir)
    if name in PHYSICS:
        return PhysicsBaseline(name)
    raise ValueError(f"unknown baseline {name!r}; one of {', '.join(BASELINES)}")
