"""How much of the planner's answer the prompt's numbers leave open, and how much the route
section closes: a probe with gradient-boosted trees (no image, no network).

Fits ``HistGradientBoostingRegressor`` on the compact model's state vector of the training
prompts (history, agents, goal, lead block: ``prompt_inputs.state_vectors``) to the planner's
3 s end point (x beyond the constant-speed distance, y) and its speed change, and scores the
test prompts; then again with the route block's target speed, its route points, and both. An
export written with ``stylevla export ... --route`` carries both, read back from its prompts.
Prints the end-point error (FDE at 3 s, the tree models' own; not the evaluation's Score) and the
share above 2 m per variant, side by side in one run.

    python benchmarks/route_information.py EXPORT_DIR [--train-samples 40000] [--seed 0]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from stylevla.compact.prompt_inputs import LEAD_STATE_DIM, state_vectors
from stylevla.export.llava import export_template, llava_path
from stylevla.export.prompt_parse import parse_prompt, split_human_turn
from stylevla.export.prompts import has_route_section

VARIANTS = {
    "prompt numbers (history, agents, goal, lead)": (),
    "+ target speed": ("speed",),
    "+ route points": ("points",),
    "+ target speed and route points": ("speed", "points"),
}


def load(export_dir: Path, split: str, limit: int | None, seed: int):
    """State vectors (with the route block last), targets and current speeds of a split."""
    template = export_template(export_dir)
    records = json.loads(llava_path(export_dir, split).read_text(encoding="utf-8"))
    if limit is not None and len(records) > limit:
        pick = np.random.default_rng(seed).choice(len(records), limit, replace=False)
        records = [records[i] for i in sorted(pick)]
    parsed = [
        parse_prompt(split_human_turn(r["conversations"][0]["value"]), template) for r in records
    ]
    x = state_vectors(parsed)
    v0 = np.array([p.current_speed for p in parsed])
    y = []
    for r, speed in zip(records, v0, strict=True):
        end = json.loads(r["conversations"][1]["value"])["states"][-1]
        y.append([end["x"] - speed * float(end["t"]), end["y"], end["v"] - speed])
    return x, np.array(y), v0


def features(x: np.ndarray, v0: np.ndarray, use: tuple[str, ...]) -> np.ndarray:
    cols = [x[:, :LEAD_STATE_DIM]]
    route = x[:, LEAD_STATE_DIM:]
    if "speed" in use:
        cols += [route[:, 1:2], route[:, 1:2] - v0[:, None]]
    if "points" in use:
        cols.append(route[:, 2:])
    return np.column_stack(cols)


def main() -> None:
    from sklearn.ensemble import HistGradientBoostingRegressor

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("export_dir", type=Path)
    ap.add_argument("--train-samples", type=int, default=40000)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    if not has_route_section(export_template(args.export_dir)):
        raise SystemExit(f"{args.export_dir} has no route section: export it with --route")
    t0 = time.perf_counter()
    x_tr, y_tr, v_tr = load(args.export_dir, "train", args.train_samples, args.seed)
    x_te, y_te, v_te = load(args.export_dir, "test", None, args.seed)
    print(f"{len(x_tr)} training and {len(x_te)} test prompts ({time.perf_counter() - t0:.0f} s)")
    print("| inputs | FDE at 3 s (m) | end point off by > 2 m | speed change MAE (m/s) |")
    print("|---|---:|---:|---:|")
    zero = np.hypot(y_te[:, 0], y_te[:, 1])
    print(
        f"| constant speed and heading | {zero.mean():.2f} | {100 * (zero > 2).mean():.1f} % | "
        f"{np.abs(y_te[:, 2]).mean():.2f} |"
    )
    for name, use in VARIANTS.items():
        f_tr, f_te = features(x_tr, v_tr, use), features(x_te, v_te, use)
        pred = np.column_stack([
            HistGradientBoostingRegressor(max_iter=300, random_state=args.seed)
            .fit(f_tr, y_tr[:, j]).predict(f_te)
            for j in range(3)
        ])  # fmt: skip
        fde = np.hypot(pred[:, 0] - y_te[:, 0], pred[:, 1] - y_te[:, 1])
        print(f"| {name} | {fde.mean():.2f} | {100 * (fde > 2).mean():.1f} % | "
              f"{np.abs(pred[:, 2] - y_te[:, 2]).mean():.2f} |", flush=True)  # fmt: skip
    print(f"({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
