"""Compact VLA quality against the issue's targets, side by side with the physics baselines.

Given a built and rendered DATA_DIR (e.g. ``stylevla build bundled synthetic:300:7`` +
``stylevla render --views bev``), this script
1. exports instruction data of the view (``--view``, BEV by default; FPV trains
   ``configs/train/compact_fpv.yaml``) twice with the same split: training paraphrases, and
   held-out paraphrases on val/test (``--held-out-commands``);
2. runs ``stylevla ablate`` with REG vs REG+PIKC (same seed, data and order; each run capped at
   ``time_limit_min`` of wall clock, 15 by default) and evaluates both on the test split;
3. evaluates the REG+PIKC model on the held-out-command test split, the four baselines and the
   two command-response references (``baseline:oracle``, ``baseline:rollout-style``); every
   evaluation asks the counterfactual queries of ``stylevla eval`` (``--counterfactual
   distinct``), so the summary has command response, effect size and the factual and
   counterfactual Scores of every run;
4. writes one side-by-side report and prints a JSON summary with every target checked.

    python benchmarks/compact_quality.py DATA_DIR [--view bev|fpv] [--out OUT_DIR] [--time-limit-min 15]
"""

from __future__ import annotations

import argparse
import json
import platform
import subprocess
import sys
import time
from pathlib import Path

from stylevla.export.llava import META_NAME, VIEWS, read_export_meta

BIN = Path(sys.executable).parent / "stylevla"
BASELINES = ("ground-truth", "constant-velocity", "constant-acceleration", "ctra")
#: References of the command-response test (the ceiling, and a perfect history reader).
REFERENCES = ("oracle", "rollout-style")


def sh(*args: object) -> None:
    cmd = [str(a) for a in args]
    print("+", " ".join(cmd), flush=True)
    subprocess.run(cmd, check=True)


def overall(run_dir: Path) -> dict:
    m = json.loads((run_dir / "metrics.json").read_text())
    o = m["overall"]
    adh = m.get("adherence") or {}
    model = adh.get("model") or {}
    gt = adh.get("ground_truth") or {}
    contrast = (adh.get("contrast") or {}).get("overall") or {}
    cr = (m.get("command_response") or {}).get("model") or {}
    return {
        "command_response": (cr.get("pooled") or {}).get("rate"),
        "command_response_cases": (cr.get("pooled") or {}).get("cases"),
        "command_response_per_feature": {
            f: v.get("rate") for f, v in (cr.get("features") or {}).items()
        },
        "effect_size": (cr.get("pooled") or {}).get("effect_size"),
        "future_identification": (cr.get("identification") or {}).get("rate"),
        "score_factual_queried": (cr.get("factual") or {}).get("score"),
        "score_counterfactual": (cr.get("counterfactual") or {}).get("score"),
        "score": o["score"],
        "score_table": o["score_table"],
        "psr": o["psr_all"],
        "mr": o["mr_all"],
        "ade": o["ade"],
        "fde": o["fde"],
        "kce": o["kce"],
        "mean_time_s": o["mean_time_s"],
        "adherence": model.get("adherent_rate_all"),
        "gt_adherence": gt.get("adherent_rate_all"),
        "contrast_agreement": contrast.get("agreement_all"),
        "contrast_cases": contrast.get("cases"),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("data_dir", type=Path)
    ap.add_argument("--view", choices=VIEWS, default="bev")
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--time-limit-min", type=float, default=15.0)
    ap.add_argument("overrides", nargs="*", help="key=value for the compact config")
    args = ap.parse_intermixed_args()  # key=value after --out too
    data = args.data_dir
    view = args.view
    out = args.out or data / ("compact_quality" if view == "bev" else f"compact_quality_{view}")
    seen, held = data / f"export_{view}", data / f"export_{view}_heldout"
    if not (seen / META_NAME).is_file():
        sh(BIN, "export", data, "--out", seen, "--view", view)
    if not (held / META_NAME).is_file():
        sh(BIN, "export", data, "--out", held, "--view", view, "--held-out-commands")
    started = time.time()
    sh(
        BIN, "ablate", "--config", f"configs/train/compact_{view}.yaml",
        "--variants", "reg+pikc,reg", "--out", out / "ablation",
        f"export_dir={seen}", f"time_limit_min={args.time_limit_min}", *args.overrides,
    )  # fmt: skip
    main_run = out / "ablation" / "runs" / "reg+pikc"
    runs = {
        "compact (reg+pikc)": main_run / "eval",
        "compact (reg)": out / "ablation/runs/reg/eval",
    }
    held_dir = out / "runs" / "compact-heldout-commands"
    if not (held_dir / "metrics.json").is_file():
        sh(
            BIN,
            "eval",
            held,
            "--split",
            "test",
            "--model",
            f"compact:{main_run}",
            "--out",
            held_dir,
        )
    runs["compact (reg+pikc), held-out commands"] = held_dir
    for b in (*BASELINES, *REFERENCES):
        d = out / "runs" / b
        if not (d / "metrics.json").is_file():
            sh(BIN, "eval", seen, "--split", "test", "--model", f"baseline:{b}", "--out", d)
        runs[f"baseline:{b}"] = d
    sh(BIN, "report", *runs.values(), "--out", out / "report")

    res = {name: overall(d) for name, d in runs.items()}
    best = res["compact (reg+pikc)"]
    gt = res["baseline:ground-truth"]
    train_meta = json.loads((main_run / "run_meta.json").read_text())
    export_meta = read_export_meta(seen)
    summary = {
        "date": time.strftime("%Y-%m-%d"),
        "machine": f"{platform.machine()}, {subprocess.getoutput('nproc')} cores",
        "data_dir": str(data),
        "view": view,
        "samples": {k: v["samples"] for k, v in export_meta["split_report"].items()},
        "train": train_meta,
        "wall_s_ablation_and_evals": round(time.time() - started, 1),
        "results": res,
        "targets": {
            "score>=0.85": best["score"] >= 0.85,
            "psr>=0.80": best["psr"] >= 0.80,
            "mr<=0.10": best["mr"] <= 0.10,
            "kce<=gt_kce": best["kce"] <= gt["kce"],
            "adherence_within_10_points_of_gt": (
                best["adherence"] is not None
                and best["gt_adherence"] is not None
                and best["adherence"] >= best["gt_adherence"] - 0.10
            ),
            "contrast>=0.80": (best["contrast_agreement"] or 0.0) >= 0.80,
            "beats_every_physics_baseline": all(
                best["score"] > res[f"baseline:{b}"]["score"] for b in BASELINES[1:]
            ),
            "trained_within_15_min": train_meta["seconds_this_session"] <= 900,
            "held_out_drop_in_score": round(
                best["score"] - res["compact (reg+pikc), held-out commands"]["score"], 4
            ),
        },
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    print(json.dumps(summary, indent=2))


if __name__ == "__main__":
    main()
