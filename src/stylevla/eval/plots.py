"""Evaluation figures (matplotlib, Agg backend): a Fig. 4-like qualitative scene, displacement
error against the horizon, and the ADE distribution, for one run or several side by side.

Design: every function takes ``load_run``-style dicts (``ids``, ``records``, ``gt``, ``pred``,
``valid``, ``model``) so one run's report and a comparison of runs share the code. The
qualitative scene is one planning state asked under as many styles as the split holds: samples
are grouped by (scenario, planning problem, step) of their instance id, the group with the most
styles wins and, among those, the earliest step (at step 0 every style's rollout still starts
from the same state, later steps have diverged). On a BEV sample the trajectories are drawn in
the image's pixel frame (ego-centred, heading-up, 60 m across the image: x forward → up,
y left → left), otherwise in metres with the same orientation.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.lines import Line2D

from stylevla.export.llava import export_template
from stylevla.export.prompt_parse import parse_prompt
from stylevla.export.prompts import DEFAULT_TEMPLATE, PromptTemplate
from stylevla.kinematics import FUTURE_DT
from stylevla.styles import STYLES

#: Width of the BEV image in metres (30 m radius).
BEV_SPAN_M = 60.0
#: Trajectory line width: thick enough to tell five apart at report size.
LINE_WIDTH = 2.5


def bev_pixels(x: np.ndarray, y: np.ndarray, width: int, height: int) -> tuple[np.ndarray, ...]:
    """Ego-frame metres → BEV pixel (col, row): ``col = c_x − y·s``, ``row = c_y − x·s`` with
    ``s = width / 60`` and ``c = (size − 1) / 2`` (448 px: s = 7.467, c = 223.5)."""
    s = width / BEV_SPAN_M
    return (width - 1) / 2 - np.asarray(y) * s, (height - 1) / 2 - np.asarray(x) * s


def goal_from_prompt(
    prompt: str, template: PromptTemplate = DEFAULT_TEMPLATE
) -> tuple[float, float] | None:
    """The goal point ``(x, y)`` of the prompt's Goal section (``export.prompt_parse``), or None
    if it has none."""
    try:
        goal = parse_prompt(prompt, template).goal
    except ValueError:  # no history: not a prompt of ours
        return None
    x, y = goal.get("x"), goal.get("y")
    return None if x is None or y is None else (float(x), float(y))


def _prompt(rec: dict[str, Any]) -> str:
    for c in rec.get("conversations", []):
        if c.get("from") == "human":
            return str(c.get("value", ""))
    return ""


def _scene_key(iid: str) -> tuple[str, str, int] | None:
    parts = iid.split("__")
    if len(parts) != 4:
        return None
    try:
        return parts[0], parts[1], int(parts[3])
    except ValueError:
        return None


def pick_scene(records: Sequence[dict[str, Any]]) -> list[int]:
    """Indices of the samples of one scene (one per style, ``STYLES`` order): the (scenario,
    planning problem, step) with the most styles, then the earliest step; a single sample if no
    id parses."""
    groups: dict[tuple[str, str, int], dict[str, int]] = {}
    for i, rec in enumerate(records):
        key = _scene_key(str(rec["id"]))
        if key is not None:
            groups.setdefault(key, {}).setdefault(str(rec.get("meta", {}).get("style")), i)
    if not groups:
        return [0] if records else []
    key = min(groups, key=lambda k: (-len(groups[k]), k[2], k[0], k[1]))
    members = groups[key]
    order = [s for s in STYLES if s in members] + sorted(s for s in members if s not in STYLES)
    return [members[s] for s in order]


def _colours(n: int) -> list[Any]:
    cmap = plt.get_cmap("tab10")
    return [cmap(i % 10) for i in range(n)]


def qualitative_figure(
    runs: Sequence[dict[str, Any]], export_dir: str | Path, out_path: str | Path
) -> Path | None:
    """One panel per style of one scene: BEV image (if any), goal, ground truth and each run's
    prediction (a run that failed on the sample is named in the panel's title); one legend below
    the panels."""
    if not runs or not runs[0]["records"]:
        return None
    base = runs[0]
    picked = pick_scene(base["records"])
    if not picked:
        return None
    export_dir = Path(export_dir)
    template = export_template(export_dir)
    fig, axes = plt.subplots(1, len(picked), figsize=(4.2 * len(picked), 4.6), squeeze=False)
    colours = _colours(len(runs))
    for ax, i in zip(axes[0], picked, strict=True):
        rec = base["records"][i]
        meta = rec.get("meta", {})
        to_xy, use_img = _frame_axes(ax, export_dir, rec)
        ox, oy = to_xy(np.array([0.0]), np.array([0.0]))
        ax.plot(ox, oy, marker="^", color="white" if use_img else "black", ms=7, ls="none")
        goal = goal_from_prompt(_prompt(rec), template)
        if goal is not None:
            gx, gy = to_xy(np.array([goal[0]]), np.array([goal[1]]))
            ax.plot(gx, gy, marker="*", color="gold", mec="black", ms=13, ls="none", label="goal")
        gt = base["gt"][i]
        px, py = to_xy(gt[:, 0], gt[:, 1])
        ax.plot(px, py, "-o", color="black", lw=LINE_WIDTH + 1, ms=4, label="ground truth")
        failed = []
        for run, col in zip(runs, colours, strict=True):
            try:
                j = run["ids"].index(rec["id"])
            except ValueError:
                continue
            if not run["valid"][j]:
                failed.append(str(run["model"]))
                continue
            p = run["pred"][j]
            qx, qy = to_xy(p[:, 0], p[:, 1])
            ax.plot(qx, qy, "-o", color=col, lw=LINE_WIDTH, ms=3.5)
        title = f"{meta.get('style', '?')}"
        if failed:
            title += "\nfailed: " + ", ".join(failed)
        ax.set_title(title, fontsize=10)
        if not use_img:
            ax.set_xlabel("−y (m, left)")
            ax.set_ylabel("x (m, forward)")
        ax.set_xticks([])
        ax.set_yticks([])
    scene = base["records"][picked[0]]
    fig.suptitle(
        f"{scene.get('meta', {}).get('scenario_id', scene['id'])} — one scene under each style",
        fontsize=10,
    )
    handles = [
        Line2D([], [], marker="*", color="gold", mec="black", ms=11, ls="none", label="goal"),
        Line2D([], [], color="black", lw=LINE_WIDTH + 1, marker="o", ms=4, label="ground truth"),
        *(
            Line2D([], [], color=col, lw=LINE_WIDTH, marker="o", ms=3.5, label=str(run["model"]))
            for run, col in zip(runs, colours, strict=True)
        ),
    ]
    _legend_below(fig, handles)
    return _save(fig, out_path)


def _displacement(run: dict[str, Any]) -> np.ndarray:
    """(n_generated, T) Euclidean error of each generated prediction."""
    v = np.asarray(run["valid"], dtype=bool)
    d = run["pred"][v, :, :2] - run["gt"][v, :, :2]
    return np.sqrt((d * d).sum(axis=-1))


def error_vs_horizon(runs: Sequence[dict[str, Any]], out_path: str | Path) -> Path:
    """Mean displacement error (m) at each future step per run, over generated samples."""
    fig, ax = plt.subplots(figsize=(5.5, 3.8))
    for run, col in zip(runs, _colours(len(runs)), strict=True):
        d = _displacement(run)
        if d.size == 0:
            ax.plot([], [], color=col, label=f"{run['model']}* (nothing generated)")
            continue
        t = np.arange(1, d.shape[1] + 1) * FUTURE_DT
        ax.plot(t, d.mean(axis=0), "-o", color=col, ms=3, label=str(run["model"]))
    ax.set_xlabel("horizon (s)")
    ax.set_ylabel("mean displacement error (m)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return _save(fig, out_path)


def ade_distribution(runs: Sequence[dict[str, Any]], out_path: str | Path) -> Path:
    """Box plot of per-sample ADE (m) over generated samples, one box per run."""
    fig, ax = plt.subplots(figsize=(max(4.0, 1.4 * len(runs) + 2), 3.8))
    data = [_displacement(run).mean(axis=1) if run["valid"].any() else [] for run in runs]
    labels = [str(r["model"]) + ("" if r["valid"].any() else "*") for r in runs]
    ax.boxplot([np.asarray(d) if len(d) else np.array([np.nan]) for d in data])
    ax.set_xticks(range(1, len(runs) + 1), labels, rotation=20, fontsize=8)
    ax.set_ylabel("ADE (m)")
    ax.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    return _save(fig, out_path)


def _legend_below(fig: Any, handles: Sequence[Any]) -> None:
    """One legend for the whole figure, in a strip below the panels (never over a frame), and
    room above them for the figure's title."""
    ncol = min(len(handles), 6)
    rows = -(-len(handles) // ncol)
    strip = 0.07 + 0.05 * rows
    fig.tight_layout(rect=(0, strip, 1, 0.92 if fig.get_suptitle() else 1))
    fig.legend(handles=handles, loc="lower center", ncol=ncol, fontsize=8, frameon=False)


def style_colours() -> dict[str, Any]:
    """One fixed colour per style (the same in every figure)."""
    cmap = plt.get_cmap("tab10")
    return {s: cmap(i) for i, s in enumerate(STYLES)}


def _frame_axes(ax: Any, export_dir: Path, rec: dict[str, Any]):
    """Draw the sample's BEV frame (if any) into ``ax``; returns the metres → plot mapping and
    whether an image was drawn."""
    meta = rec.get("meta", {})
    img_path = export_dir / str(rec.get("image", ""))
    if meta.get("view", "bev") == "bev" and img_path.is_file():
        from PIL import Image

        with Image.open(img_path) as im:
            img = np.asarray(im.convert("RGB"))
        h, w = img.shape[:2]
        ax.imshow(img)
        ax.set_xlim(-0.5, w - 0.5)
        ax.set_ylim(h - 0.5, -0.5)
        return (lambda x, y: bev_pixels(x, y, w, h)), True
    ax.set_aspect("equal", adjustable="datalim")
    return (lambda x, y: (-np.asarray(y), np.asarray(x))), False


def pick_response_state(cf: dict[str, Any]) -> int | None:
    """The queried state whose styles' planner futures spread the most (largest pairwise ADE),
    or None without counterfactual queries."""
    if not cf or not cf.get("ids"):
        return None
    from stylevla.eval.counterfactual import pairwise_ade

    spread = np.nan_to_num(pairwise_ade(cf["gt"]), nan=0.0).max(axis=(-2, -1))
    return int(np.argmax(spread))


def command_figure(
    runs: Sequence[dict[str, Any]], export_dir: str | Path, out_path: str | Path
) -> Path | None:
    """One state asked with all five commands (the paper's Fig. 4, from one state): the planner's
    five futures from it, beside each run's answers to the five commands, over the same frame
    and in the same style colours. None when no run asked counterfactual queries."""
    with_cf = [r for r in runs if r.get("counterfactual", {}).get("ids")]
    if not with_cf:
        return None
    base = with_cf[0]["counterfactual"]
    i = pick_response_state(base)
    sid = base["ids"][i]
    rec = next(r for r in with_cf[0]["records"] if str(r["id"]) == sid)
    export_dir = Path(export_dir)
    colours = style_colours()
    panels = [("planner futures (the targets)", base, True)] + [
        (str(r["model"]), r["counterfactual"], False) for r in with_cf
    ]
    fig, axes = plt.subplots(1, len(panels), figsize=(4.6 * len(panels), 5.0), squeeze=False)
    drawn: list[np.ndarray] = []
    for ax, (title, cf, is_gt) in zip(axes[0], panels, strict=True):
        to_xy, use_img = _frame_axes(ax, export_dir, rec)
        ox, oy = to_xy(np.array([0.0]), np.array([0.0]))
        drawn.append(np.column_stack([ox, oy]))
        ax.plot(ox, oy, marker="^", color="white" if use_img else "black", ms=8, ls="none")
        failed, answers = [], []
        try:
            k = cf["ids"].index(sid)
        except ValueError:
            k = None
        for j, style in enumerate(STYLES):
            if k is None or not cf["asked"][k, j]:
                continue
            if is_gt:
                traj = cf["gt"][k, j]
            elif cf["valid"][k, j]:
                traj = cf["pred"][k, j]
            else:
                failed.append(style)
                continue
            qx, qy = to_xy(traj[:, 0], traj[:, 1])
            drawn.append(np.column_stack([qx, qy]))
            answers.append(traj)
            ax.plot(qx, qy, "-o", color=colours[style], lw=LINE_WIDTH, ms=3.5)
        sub = "" if not failed else "\nfailed: " + ", ".join(failed)
        if len(answers) > 1 and all(np.array_equal(a, answers[0]) for a in answers[1:]):
            sub += "\n(the same answer to every command)"
        ax.set_title(title + sub, fontsize=10)
        ax.set_xticks([])
        ax.set_yticks([])
    _zoom(axes[0], np.concatenate(drawn))
    own = STYLES[int(base["state_style"][i])]
    fig.suptitle(f"{sid}: one state ({own} rollout) asked with every style command", fontsize=10)
    handles = [
        Line2D([], [], color=colours[s], lw=LINE_WIDTH, marker="o", ms=3.5, label=s) for s in STYLES
    ]
    _legend_below(fig, handles)
    return _save(fig, out_path)


def _zoom(axes: Sequence[Any], points: np.ndarray, margin: float = 0.25) -> None:
    """The same square window on every panel around ``points`` (plot coordinates), so small
    differences between trajectories are visible; never larger than the frame shown."""
    pts = points[np.isfinite(points).all(axis=1)]
    if not len(pts):
        return
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    half = 0.5 * (hi - lo).max() * (1 + 2 * margin) + 1.0
    centre = 0.5 * (lo + hi)
    for ax in axes:
        x0, x1 = sorted(ax.get_xlim())
        y0, y1 = sorted(ax.get_ylim())
        h = min(half, 0.5 * (x1 - x0), 0.5 * (y1 - y0))
        cx = float(np.clip(centre[0], x0 + h, x1 - h))
        cy = float(np.clip(centre[1], y0 + h, y1 - h))
        ax.set_xlim(cx - h, cx + h)
        if ax.yaxis_inverted():
            ax.set_ylim(cy + h, cy - h)
        else:
            ax.set_ylim(cy - h, cy + h)


def command_response_bars(
    names: Sequence[str], responses: Sequence[dict[str, Any] | None], out_path: str | Path
) -> Path | None:
    """Command response (%) per feature and pooled, one bar per run, with the references'
    levels (a style-blind model 0 %, the oracle 100 %). None when no run has the numbers."""
    from stylevla.eval.command_response import FEATURES

    rows = [(n, r["model"]) for n, r in zip(names, responses, strict=True) if r]
    if not rows:
        return None
    labels = [*FEATURES, "pooled"]
    x = np.arange(len(labels))
    width = 0.8 / len(rows)
    fig, ax = plt.subplots(figsize=(max(6.5, 1.2 * len(labels) + 0.5 * len(rows)), 4.2))
    for i, ((name, block), col) in enumerate(zip(rows, _colours(len(rows)), strict=True)):
        values = [(block.get("features") or {}).get(f, {}).get("rate") for f in FEATURES] + [
            (block.get("pooled") or {}).get("rate")
        ]
        heights = [100.0 * v if v is not None and v == v else 0.0 for v in values]
        pos = x - 0.4 + width * (i + 0.5)
        ax.bar(pos, heights, width, color=col, label=name)
        for px, h, v in zip(pos, heights, values, strict=True):
            label = "–" if v is None or v != v else f"{h:.0f}"
            ax.text(px, h + 1.0, label, ha="center", va="bottom", fontsize=7)
    ax.axhline(100.0, color="black", ls="--", lw=1, label="oracle (100 %)")
    ax.axhline(0.0, color="grey", lw=1)
    ax.set_xticks(x, [lab.replace("_", " ") for lab in labels], fontsize=8)
    ax.set_ylabel("command response (%)")
    ax.set_ylim(0, 112)
    ax.grid(alpha=0.3, axis="y")
    handles, _ = ax.get_legend_handles_labels()
    _legend_below(fig, handles)
    return _save(fig, out_path)


def _save(fig: Any, out_path: str | Path) -> Path:
    out = Path(out_path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def figures_for_runs(
    runs: Sequence[dict[str, Any]],
    export_dir: str | Path,
    out_dir: str | Path,
    metrics: Sequence[dict[str, Any]] | None = None,
) -> list[Path]:
    """All figures for ``runs`` (``load_run`` dicts; ``metrics`` their ``metrics.json`` dicts,
    same order) into ``out_dir``: ``qualitative.png``, ``command_state.png``,
    ``command_response.png`` (with metrics), ``error_vs_horizon.png``, ``ade_distribution.png``;
    returns the paths written."""
    out_dir = Path(out_dir)
    candidates = [
        qualitative_figure(runs, export_dir, out_dir / "qualitative.png"),
        command_figure(runs, export_dir, out_dir / "command_state.png"),
    ]
    if metrics is not None:
        candidates.append(
            command_response_bars(
                [str(r["model"]) for r in runs],
                [m.get("command_response") for m in metrics],
                out_dir / "command_response.png",
            )
        )
    paths = [p for p in candidates if p is not None]
    if runs:
        paths.append(error_vs_horizon(runs, out_dir / "error_vs_horizon.png"))
        paths.append(ade_distribution(runs, out_dir / "ade_distribution.png"))
    return paths
