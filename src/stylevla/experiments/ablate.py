"""``stylevla ablate``: train loss variants (and data subsets) alike, evaluate each, compare.

Design: every run is the same config with only ``variant``, ``subset`` and ``out_dir``
overridden, so the seed and the data order are the same by construction (both trainers draw
their order from the seed alone); compact runs also share one decoded-frame cache. A run whose
``final/`` exists is not trained again and an evaluation whose ``metrics.json`` exists is not
redone, so a killed ablation continues where it stopped. Each run is evaluated by the harness
(``run_predictions`` + ``evaluate_run``) on one split; the result is ``ablation.md`` /
``.csv`` / ``.json`` with the paper's columns, ``ablation.png`` (Score, PSR, ADE, FDE, KCE per
variant, against the training-set size when several subsets are run) and the harness's
side-by-side report under ``report/``.
"""

from __future__ import annotations

import csv
import io
import json
import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from stylevla.dataset.store import atomic_write_json, atomic_write_text
from stylevla.train.config import is_compact, load_config_dict

#: Columns of the ablation table: (key of ``eval.report.table_row``, header, format, scale).
COLUMNS: tuple[tuple[str, str, str, float], ...] = (
    ("score", "Score", "{:.3f}", 1.0),
    ("psr", "PSR (%)", "{:.1f}", 100.0),
    ("mr", "MR (%)", "{:.1f}", 100.0),
    ("ade", "ADE (m)", "{:.2f}", 1.0),
    ("fde", "FDE (m)", "{:.2f}", 1.0),
    ("kce", "KCE (m)", "{:.3f}", 1.0),
    ("mae_v", "MAE_v (m/s)", "{:.2f}", 1.0),
    ("mae_heading", "MAE_θ (rad)", "{:.3f}", 1.0),
    ("adherence", "Adherence (%)", "{:.1f}", 100.0),
    ("contrast", "Contrast (%)", "{:.1f}", 100.0),
)


def run_name(variant: str, subset: int | None) -> str:
    """Folder name of one ablation run (``ce+reg``, ``ce+reg+pikc@4500``)."""
    key = variant.replace(" ", "").lower()
    return key if subset is None else f"{key}@{subset}"


def _model_spec(data: dict[str, Any], run_dir: Path) -> str:
    """The evaluation harness's MODEL for a trained run."""
    if is_compact(data):
        return f"compact:{run_dir}"
    model = str(data.get("model") or "Qwen/Qwen3-VL-4B-Instruct")
    base = run_dir / "tiny_model" if model.startswith("tiny:") else model
    return f"hf:{base}:{run_dir / 'final'}"


def _fmt(value: Any, fmt: str, scale: float) -> str:
    return "n/a" if value is None else fmt.format(value * scale)


def run_ablation(
    config_path: str | os.PathLike[str],
    variants: Sequence[str],
    subsets: Sequence[int | None] = (None,),
    overrides: Sequence[str] = (),
    out_dir: str | os.PathLike[str] | None = None,
    split: str = "test",
    limit: int | None = None,
    max_tokens: int | None = None,
    on_stage: Callable[[str], None] | None = None,
) -> Path:
    """Train and evaluate every (subset, variant); return the path of ``ablation.md``."""
    from stylevla.eval.cli_glue import runner_from_options
    from stylevla.eval.evaluate import METRICS_NAME, compare_runs, evaluate_run
    from stylevla.eval.report import table_row
    from stylevla.eval.run import run_predictions
    from stylevla.experiments.runs import main_train

    say = on_stage or (lambda _msg: None)
    base = load_config_dict(config_path, list(overrides))
    export_dir = base.get("export_dir")
    if not export_dir:
        raise ValueError("export_dir is not set (export_dir=PATH on the command line)")
    if not variants:
        raise ValueError("no variants given (e.g. --variants ce,ce+reg,ce+reg+pikc)")
    root = Path(out_dir) if out_dir is not None else Path(base.get("out_dir", "runs")) / "ablation"
    root.mkdir(parents=True, exist_ok=True)
    records: list[dict[str, Any]] = []
    eval_dirs: list[Path] = []
    for subset in subsets:
        for variant in variants:
            name = run_name(variant, subset)
            run_dir = root / "runs" / name
            extra = [f"variant={variant}", f"out_dir={run_dir}"]
            extra.append(f"subset={'null' if subset is None else int(subset)}")
            if is_compact(base):
                extra.append(f"cache_dir={root / 'cache'}")
            if not (run_dir / "final").is_dir():
                say(f"training {name}")
                started = any(run_dir.glob("checkpoint-*")) or any(
                    run_dir.glob("checkpoints/checkpoint-*")
                )
                resume = ["resume_from_checkpoint=last"] if started else []
                main_train(config_path, [*overrides, *extra, *resume])
            eval_dir = run_dir / "eval"
            if not (eval_dir / METRICS_NAME).is_file():
                say(f"evaluating {name} on {split}")
                runner = runner_from_options(_model_spec(base, run_dir), max_tokens=max_tokens)
                try:
                    run_predictions(export_dir, split, runner, eval_dir, limit)
                finally:
                    runner.close()
                metrics = evaluate_run(eval_dir, export_dir)
            else:
                metrics = json.loads((eval_dir / METRICS_NAME).read_text(encoding="utf-8"))
            eval_dirs.append(eval_dir)
            records.append(
                {"run": name, "variant": variant, "subset": subset, **table_row(metrics)}
            )
    atomic_write_json(root / "ablation.json", {"split": split, "runs": records})
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(records[0]))
    writer.writeheader()
    for rec in records:
        writer.writerow({k: "" if v is None else v for k, v in rec.items()})
    atomic_write_text(root / "ablation.csv", buf.getvalue())
    figure = plot_ablation(records, root / "ablation.png")
    compare_runs(eval_dirs, root / "report")
    header = "| Variant | Train samples | " + " | ".join(c[1] for c in COLUMNS) + " |"
    lines = [
        f"# Ablation ({split} split of {export_dir})\n",
        "Same config, seed and data order for every run; only the loss variant (and the "
        "training subset) differ. Score in the per-sample form (docs/evaluation.md).\n",
        header,
        "|" + "---|" * (len(COLUMNS) + 2),
    ]
    for rec in records:
        cells = [_fmt(rec.get(k), f, s) for k, _, f, s in COLUMNS]
        subset = "all" if rec["subset"] is None else str(rec["subset"])
        lines.append(f"| {rec['variant']} | {subset} | " + " | ".join(cells) + " |")
    lines += [
        "",
        f"![ablation]({figure.name})",
        "",
        "Side by side: [report/report.md](report/report.md)",
    ]
    return atomic_write_text(root / "ablation.md", "\n".join(lines) + "\n")


def plot_ablation(records: Sequence[dict[str, Any]], out_path: str | os.PathLike[str]) -> Path:
    """Score, PSR, ADE, FDE and KCE per variant: bars for one subset, lines over subsets."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keys = [
        ("score", "Score"),
        ("psr", "PSR"),
        ("ade", "ADE (m)"),
        ("fde", "FDE (m)"),
        ("kce", "KCE (m)"),
    ]
    variants = list(dict.fromkeys(r["variant"] for r in records))
    subsets = list(dict.fromkeys(r["subset"] for r in records))
    fig, axes = plt.subplots(1, len(keys), figsize=(3.0 * len(keys), 3.0))
    for ax, (key, label) in zip(axes, keys, strict=True):
        if len(subsets) > 1:
            for v in variants:
                pts = [
                    (r["subset"], r.get(key))
                    for r in records
                    if r["variant"] == v and r["subset"] is not None and r.get(key) is not None
                ]
                if pts:
                    xs, ys = zip(*sorted(pts), strict=True)
                    ax.plot(xs, ys, marker="o", label=v)
            ax.set_xlabel("training samples")
        else:
            vals = [
                next((r.get(key) for r in records if r["variant"] == v), None) for v in variants
            ]
            ax.bar(range(len(variants)), [0.0 if x is None else x for x in vals])
            ax.set_xticks(range(len(variants)), variants, rotation=30, ha="right")
        ax.set_title(label)
        ax.grid(True, alpha=0.3)
    if len(subsets) > 1:
        axes[0].legend(fontsize="small")
    fig.tight_layout()
    out = Path(out_path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=130)
    plt.close(fig)
    return out
