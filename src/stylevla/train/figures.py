"""Training-dynamics figure of StyleVLA fine-tuning (like the paper's Fig. 3).

Design: reads the Trainer's ``log_history`` (or ``train_log.jsonl``) and draws two stacked
panels sharing the step axis: top, the loss terms ``L_total``, ``L_ce``, ``L_reg``,
``L_pikc``; bottom, the learned log-variances ``w_ce`` and ``w_reg`` (precision ``exp(-w)``).
Terms that never appear (e.g. the ``ce`` variant has no regression) are left out. Uses the
non-interactive Agg backend so it runs on headless training nodes.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

#: (log key, legend label) of the top panel.
LOSS_CURVES: tuple[tuple[str, str], ...] = (
    ("loss_total", r"$\mathcal{L}_\mathrm{total}$"),
    ("loss_ce", r"$\mathcal{L}_\mathrm{ce}$"),
    ("loss_reg", r"$\mathcal{L}_\mathrm{reg}$"),
    ("loss_pikc", r"$\mathcal{L}_\mathrm{pikc}$"),
    ("loss_gate", r"$\mathcal{L}_\mathrm{gate}$"),  # the compact model's cruise gate
)
#: (log key, legend label) of the bottom panel.
WEIGHT_CURVES: tuple[tuple[str, str], ...] = (
    ("w_ce", r"$w_\mathrm{ce}$"),
    ("w_reg", r"$w_\mathrm{reg}$"),
)


def read_log(path: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """The records of a ``train_log.jsonl``."""
    lines = Path(path).read_text(encoding="utf-8").splitlines()
    return [json.loads(line) for line in lines if line.strip()]


def _series(history: Iterable[Mapping[str, Any]], key: str) -> tuple[list[float], list[float]]:
    steps, values = [], []
    for rec in history:
        if key in rec and "step" in rec:
            steps.append(float(rec["step"]))
            values.append(float(rec[key]))
    return steps, values


def plot_train_dynamics(
    history: Iterable[Mapping[str, Any]], out_path: str | os.PathLike[str]
) -> Path:
    """Draw the loss terms (top) and ``w_ce``/``w_reg`` (bottom) of ``history`` to ``out_path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    history = list(history)
    fig, (top, bottom) = plt.subplots(2, 1, sharex=True, figsize=(6.0, 5.0))
    any_loss = any_w = False
    for key, label in LOSS_CURVES:
        steps, values = _series(history, key)
        if steps and any(v != 0.0 for v in values):
            top.plot(steps, values, label=label)
            any_loss = True
    for key, label in WEIGHT_CURVES:
        steps, values = _series(history, key)
        if steps and (key in ("w_ce", "w_reg")):
            bottom.plot(steps, values, label=label)
            any_w = True
    top.set_ylabel("loss")
    bottom.set_ylabel("log-variance $w$")
    bottom.set_xlabel("step")
    if any_loss:
        top.legend(loc="upper right")
    if any_w:
        bottom.legend(loc="upper right")
    for ax in (top, bottom):
        ax.grid(True, alpha=0.3)
    fig.tight_layout()
    out = Path(out_path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=150)
    plt.close(fig)
    return out
