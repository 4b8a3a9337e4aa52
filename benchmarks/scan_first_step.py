"""Plan only the first step of every planning problem of every file: a quick pass that finds the
loader's and the planner's errors on a large set of scenarios (the real corpus) in minutes, where
a full `stylevla build` takes hours.

Per file it reads the scenario the way `build` does (`scenarios.load.load_episodes`), builds the
planner of each usable problem (reference path, curvilinear frame, collision world, occlusion
model) and plans its initial state for all five styles once. It counts files whose problems all
load and plan, files skipped with the loader's reason (the same reasons `build` records), and
errors of the first planning step, grouped by their message; `--out FILE` writes one JSON line
per file. Each file runs in a supervised worker (`dataset.pool.run_supervised`) with a time
limit, so one bad file cannot stop the scan. It does not replace the build: later steps of a
rollout can still fail where the first did not.

    python benchmarks/scan_first_step.py CORPUS_DIR [--workers 2] [--skip-built DATA_DIR] [--out scan.jsonl]
"""

from __future__ import annotations

import argparse
import collections
import json
import re
import sys
import time
from pathlib import Path


def scan_file(path: str) -> dict:
    """Load ``path``, plan the first step of each usable problem; what happened, per problem."""
    from stylevla.planner.frenet import FrenetStylePlanner, PlannerConfig
    from stylevla.scenarios.load import ScenarioError, load_episodes

    try:
        episodes, skipped = load_episodes(Path(path))
    except ScenarioError as exc:
        return {"file": path, "status": "skipped", "reason": str(exc), "problems": []}
    problems = [{"id": pid, "status": "skipped", "reason": why} for pid, why in skipped]
    for episode in episodes:
        try:
            planner = FrenetStylePlanner(episode, PlannerConfig())
            planner.plan(episode.initial)
            problems.append({"id": episode.planning_problem_id, "status": "planned"})
        except Exception as exc:  # the scan collects every error
            problems.append(
                {
                    "id": episode.planning_problem_id,
                    "status": "error",
                    "reason": f"{type(exc).__name__}: {exc}"[:300],
                }
            )
    status = "error" if any(p["status"] == "error" for p in problems) else "ok"
    return {"file": path, "status": status, "problems": problems}


def _group(reason: str) -> str:
    """A reason without its numbers and ids, for counting alike ones together."""
    return re.sub(r"\d+(\.\d+)?", "N", reason)[:160]


def main() -> None:
    from stylevla.dataset.pool import Limits, TaskFailed, run_supervised

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("corpus", type=Path)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--time-limit", type=float, default=600.0)
    ap.add_argument("--skip-built", type=Path, default=None, help="DATA_DIR whose files to skip")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args()
    files = sorted(str(p) for p in args.corpus.rglob("*.xml"))
    if args.skip_built:
        manifest = json.loads((args.skip_built / "manifest.json").read_text())
        built = {Path(e["file"]).name for e in manifest["scenarios"].values()}
        files = [f for f in files if Path(f).name not in built]
    if not files:
        sys.exit(f"no .xml files to scan under {args.corpus}")
    print(f"scanning {len(files)} files with {args.workers} workers", flush=True)
    counts: collections.Counter = collections.Counter()
    reasons: collections.Counter = collections.Counter()
    start = time.perf_counter()
    out = args.out.open("w", encoding="utf-8") if args.out else None
    results = run_supervised(scan_file, files, args.workers, Limits(time_s=args.time_limit))
    for done, (index, result) in enumerate(results, 1):
        if isinstance(result, TaskFailed):
            result = {"file": files[index], "status": "killed", "reason": result.reason}
        counts[result["status"]] += 1
        if result.get("reason"):
            reasons[(result["status"], _group(result["reason"]))] += 1
        for p in result.get("problems", []):
            counts[f"problems {p['status']}"] += 1
            if p["status"] != "planned":
                reasons[(f"problem {p['status']}", _group(p["reason"]))] += 1
        if out:
            out.write(json.dumps(result) + "\n")
            out.flush()
        if done % 50 == 0:
            print(f"{done}/{len(files)} files, {time.perf_counter() - start:.0f} s", flush=True)
    if out:
        out.close()
    print(f"{len(files)} files in {time.perf_counter() - start:.0f} s: {dict(counts)}")
    for (kind, reason), n in reasons.most_common():
        print(f"{n:5d}  {kind}: {reason}")


if __name__ == "__main__":
    main()
