"""Where the styles differ: cost-term scales, same-choice rates per scenario family, |v²κ|.

Three measurements (issue 15, item 1), each printed as a plain table:

- ``costs FILES...``: roll out the default style of each file's first planning problem and, at
  every replanning step, take the planner's cost matrix C (feasible candidates × terms). Per term:
  the median over steps of the spread of the raw term over the step's candidates (10th–90th
  percentile), and that spread times each style's weight next to the shared reference-path term
  at weight 5.0. A term whose weighted spread is far below the others' cannot move a choice.
  Also the share of steps at which the five styles' choices are all the same candidate.
- ``families DATA_DIR [--tol M]``: per scenario family (the map name of the scenario id, e.g.
  ``SynthStraight``, or the country of a real file) and per style pair, the share of states in
  which both styles choose the same trajectory (``style_gap`` < tol), from the built dataset.
- ``latacc DATA_DIR``: per style, the distribution of |v·Δψ/Δt| (≈ |v²κ|) of the futures at their
  2 Hz states: median, 95th percentile, maximum, share above 4 and 6 m/s².

Run with the worktree's sources first on the path, e.g.
``PYTHONPATH=src python benchmarks/style_separation.py families data/style300``.
"""

from __future__ import annotations

import argparse
import itertools
import re
from collections import defaultdict
from pathlib import Path

import numpy as np

from stylevla.styles import STYLES


def family(scenario_id: str) -> str:
    """``SynthStraight`` for ``ZAM_SynthStraight-1_3_T-1``; ``DEU`` etc. for real files."""
    country, _, rest = scenario_id.partition("_")
    name = re.split(r"-\d", rest, maxsplit=1)[0]
    return name if name.startswith("Synth") else country


# ------------------------------------------------------------------------------------ costs
def cost_scales(files: list[Path], max_steps: int) -> None:
    from stylevla.planner.frenet import COST_TERMS, FrenetStylePlanner, style_weight_matrix
    from stylevla.planner.rollout import REPLAN_STEPS
    from stylevla.scenarios.load import ScenarioError, load_episodes

    weights = style_weight_matrix(STYLES)
    spreads: list[np.ndarray] = []
    same = 0
    steps = 0
    for f in files:
        try:
            ep = load_episodes(f)[0][0]
        except ScenarioError as exc:
            print(f"skip {f.name}: {exc}")
            continue
        planner = FrenetStylePlanner(ep)
        state = ep.initial
        for _ in range(max_steps):
            res = planner.plan(state)
            if res.n_feasible < 2:
                break
            c = res.costs
            spreads.append(np.percentile(c, 90, axis=0) - np.percentile(c, 10, axis=0))
            steps += 1
            same += len({res.choices[s] for s in STYLES}) == 1
            traj = res.trajectories["default"]
            if traj is None or state.time_step + REPLAN_STEPS >= ep.last_step:
                break
            if ep.goal.reached(state):
                break
            state = traj.state_at(REPLAN_STEPS, state.time_step + REPLAN_STEPS)
    if not spreads:
        print("no planning steps")
        return
    med = np.median(np.stack(spreads), axis=0)
    print(f"{steps} planning steps from {len(files)} files; all five styles chose the same")
    print(f"candidate at {100.0 * same / steps:.1f} % of them")
    print()
    head = f"{'term':<28}{'raw p10-p90':>12}" + "".join(f"{s:>10}" for s in STYLES)
    print(head)
    for j, term in enumerate(COST_TERMS):
        cells = "".join(f"{weights[k, j] * med[j]:>10.3f}" for k in range(len(STYLES)))
        print(f"{term:<28}{med[j]:>12.3f}{cells}")


# --------------------------------------------------------------------------------- families
def _read(data_dir: Path, columns: list[str]):
    from stylevla.dataset.store import DatasetStore

    return DatasetStore(data_dir).read_instances(columns=columns).to_pylist()


def families(data_dir: Path, tol: float) -> None:
    rows = _read(data_dir, ["scenario_id", "style", "style_gap"])
    same: dict[tuple[str, str, str], list[bool]] = defaultdict(list)
    fams: dict[str, int] = defaultdict(int)
    for r in rows:
        fam = family(r["scenario_id"])
        fams[fam] += 1
        for other, gap in (r["style_gap"] or {}).items():
            if gap is None or other == r["style"]:
                continue
            a, b = sorted((r["style"], other), key=STYLES.index)
            same[(fam, a, b)].append(gap < tol)
            same[("all", a, b)].append(gap < tol)
    pairs = list(itertools.combinations(STYLES, 2))
    print(f"same-choice share (%) per style pair, style_gap < {tol:g} m")
    print(f"{'family':<20}{'states':>7}" + "".join(f"{a[:3]}/{b[:3]:<4}" for a, b in pairs))
    for fam in [*sorted(fams), "all"]:
        n = fams[fam] if fam != "all" else len(rows)
        cells = ""
        for a, b in pairs:
            v = same.get((fam, a, b))
            cells += f"{100.0 * np.mean(v):>8.1f}" if v else f"{'–':>8}"
        print(f"{fam:<20}{n:>7}{cells}")


# ----------------------------------------------------------------------------------- latacc
def latacc(data_dir: Path) -> None:
    from stylevla.dataset.instance import FUTURE_DT, STATE_COLUMNS
    from stylevla.kinematics import wrap_angle

    iv, ih = STATE_COLUMNS.index("v"), STATE_COLUMNS.index("heading")
    rows = _read(data_dir, ["style", "future", "kept"])
    by_style: dict[str, list[np.ndarray]] = defaultdict(list)
    for r in rows:
        f = np.asarray(r["future"], dtype=float)
        if f.ndim != 2 or len(f) < 1:
            continue
        heading = np.concatenate([[0.0], f[:, ih]])  # t = 0: heading 0 in the ego frame
        rate = wrap_angle(np.diff(heading)) / FUTURE_DT
        by_style[r["style"]].append(np.abs(f[:, iv] * rate))
    print("|v * dpsi/dt| of the futures at 2 Hz (m/s^2)")
    print(f"{'style':<10}{'states':>8}{'median':>8}{'p95':>8}{'max':>8}{'>4 %':>8}{'>6 %':>8}")
    for s in STYLES:
        if s not in by_style:
            continue
        per_state = np.array([x.max() for x in by_style[s]])
        print(
            f"{s:<10}{len(per_state):>8}{np.median(per_state):>8.2f}"
            f"{np.percentile(per_state, 95):>8.2f}{per_state.max():>8.2f}"
            f"{100.0 * np.mean(per_state > 4.0):>8.1f}{100.0 * np.mean(per_state > 6.0):>8.1f}"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="cmd", required=True)
    c = sub.add_parser("costs")
    c.add_argument("files", nargs="+", type=Path)
    c.add_argument("--max-steps", type=int, default=40)
    f = sub.add_parser("families")
    f.add_argument("data_dir", type=Path)
    f.add_argument("--tol", type=float, default=1e-6)
    la = sub.add_parser("latacc")
    la.add_argument("data_dir", type=Path)
    args = parser.parse_args()
    if args.cmd == "costs":
        files = [p for a in args.files for p in (sorted(a.glob("*.xml")) if a.is_dir() else [a])]
        cost_scales(files, args.max_steps)
    elif args.cmd == "families":
        families(args.data_dir, args.tol)
    else:
        latacc(args.data_dir)


if __name__ == "__main__":
    main()
