"""Closed-loop tick of the compact model on one core: BEV render, prompt, inference, parsing.

Target (issue 16): a tick — the prompt fields from the driven states and the prompt text, the
native BEV frame of the ego's actual state, the compact model's answer (frame conversion,
prompt parsing, command embedding, forward pass, answer text) and parsing the answer — takes
≤ 20 ms on one core, so that 50 scenarios × 5 styles drive in minutes. Measured inside the real
loop (``drive.loop.drive_episode`` records every tick's phases), torch on one thread, no
animation, over every episode of the given scenarios and styles; the five 0.1 s steps that follow
a tick (tracker, agents, collision and road checks) are reported beside it, and the planner's
own tick for scale. Without ``--run`` a randomly initialised compact model of the default size is
used (speed does not depend on the weights).

    python benchmarks/bench_drive_tick.py [--run RUN_DIR] [--scenarios bundled ...] [--styles ...]
"""

from __future__ import annotations

import argparse
import json
import platform
import tempfile
import time
from pathlib import Path

import numpy as np


def _random_model(path: Path) -> Path:
    from stylevla.compact.model import CompactModelConfig, CompactVLA
    from stylevla.compact.text import CommandEncoder
    from stylevla.compact.train import CompactConfig, save_model
    from stylevla.export.prompts import STYLE_COMMANDS
    from stylevla.train.data import Normalizer

    model = CompactVLA(CompactModelConfig()).eval()
    encoder = CommandEncoder()
    encoder.warm([c for cs in STYLE_COMMANDS.values() for c in cs])
    save_model(path, model, Normalizer(np.zeros((6, 5)), np.ones((6, 5))), encoder, CompactConfig())
    return path


def _quantiles(values: list[float]) -> dict[str, float]:
    v = np.asarray(values) * 1000.0
    return {
        "median_ms": round(float(np.median(v)), 3),
        "p90_ms": round(float(np.percentile(v, 90)), 3),
        "mean_ms": round(float(v.mean()), 3),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run", type=Path, default=None, help="trained compact RUN_DIR")
    ap.add_argument("--scenarios", nargs="*", default=["bundled"])
    ap.add_argument("--styles", default="comfort,sporty,safety")
    args = ap.parse_args()

    import torch

    torch.set_num_threads(1)
    from stylevla.dataset.build import parse_specs
    from stylevla.drive.loop import DriveConfig, Views, drive_episode
    from stylevla.drive.policy import make_policy
    from stylevla.scenarios.load import ScenarioError, load_episodes

    run = args.run or _random_model(Path(tempfile.mkdtemp()) / "random")
    files = []
    for item in parse_specs(args.scenarios)[0]:
        files.extend(getattr(item, "paths", ()))
    styles = args.styles.split(",")
    config = DriveConfig(view="bev", animate=False)
    compact = make_policy(f"compact:{run}")
    planner = make_policy("planner:commanded")
    phases: dict[str, list[float]] = {
        "prompt": [],
        "render": [],
        "answer": [],
        "parse": [],
        "tick": [],
        "execute": [],
    }
    planner_ticks: list[float] = []
    threads_seen: set[int] = set()
    episodes = 0
    t0 = time.perf_counter()
    for path in files:
        try:
            eps = load_episodes(path)[0]
        except ScenarioError:
            continue
        for episode in eps:
            views = Views(episode)
            for style in styles:
                result = drive_episode(episode, compact, style, config, views)
                threads_seen.add(torch.get_num_threads())
                episodes += 1
                for tick in result.ticks[1:]:  # the first tick warms caches (map, command)
                    timing = tick["timing"]
                    for key in ("prompt", "render", "parse", "tick", "execute"):
                        phases[key].append(timing[key])
                    phases["answer"].append(tick["seconds"])
            ref = drive_episode(episode, planner, styles[0], config, views)
            planner_ticks.extend(t["timing"]["tick"] for t in ref.ticks[1:])
            views.close()
    wall = time.perf_counter() - t0
    out = {
        "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "machine": platform.processor() or platform.machine(),
        "python": platform.python_version(),
        # torch's threads after each compact episode (the planner ticks between them must not
        # change it: drive/planner_runner.py)
        "torch_threads": sorted(threads_seen),
        "model": "trained" if args.run else "random weights, default size",
        "episodes": episodes,
        "ticks": len(phases["tick"]),
        "phases": {k: _quantiles(v) for k, v in phases.items() if v},
        "planner_tick": _quantiles(planner_ticks) if planner_ticks else None,
        "wall_s": round(wall, 1),
        "target_tick_ms": 20.0,
    }
    out["met"] = out["phases"]["tick"]["median_ms"] <= 20.0
    print(json.dumps(out, indent=2))
    verdict = "met" if out["met"] else "missed"
    print(f"tick median {out['phases']['tick']['median_ms']:.2f} ms (target ≤ 20 ms): {verdict}")


if __name__ == "__main__":
    main()
