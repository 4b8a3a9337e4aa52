"""Where the styles differ: cost-term scales, same-choice rates per scenario family, |v²κ|.

Three measurements (issue 15, item 1), each printed as a plain table:

- ``costs FILES...``: roll out the default style of each file's first planning problem and, at
  every replanning step, take the planner's cost matrix C (feasible candidates × terms). Per term:
  the median over steps of the raw term of default's choice and of its spread over all
  candidates (10th–90th percentile), and per style the median spread of the weighted term over
  the style's 10 % cheapest candidates (the ones its choice is made among), next to the shared
  reference-path term at weight 5.0: a term whose weighted spread there is far below the
  others' cannot move a choice. Also the share of steps at which all five styles chose alike.
- ``families DATA_DIR [--tol M]``: per scenario family (the map name of the scenario id, e.g.
  ``SynthStraight``, or the country of a real file) and per style pair, the share of states in
  which both styles choose the same trajectory (``style_gap`` < tol), from the built dataset.
- ``latacc DATA_DIR``: per style, the distribution of |v·Δψ/Δt| (≈ |v²κ|) of the futures at their
  2 Hz states: median, 95th percentile, maximum, share above 4 and 6 m/s².
- ``rollout FILES... [--a-lat-max A] [--samples S --velocities N --end-times M]``: plan the
  files closed-loop without writing a dataset (the grid as ``build``'s options; e.g. before/after the lateral-acceleration limit: ``--a-lat-max 1e9`` is none) and print
  Table II over all states, the ambiguous share, |v²κ| per style and same-choice per pair.

Run with the worktree's sources first on the path, e.g.
``PYTHONPATH=src python benchmarks/style_separation.py families data/style300``.
"""

from __future__ import annotations

import argparse
import itertools
import re
from collections import defaultdict
from pathlib import Path
from typing import Any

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
    spreads, chosen, near = [], [], []
    same = steps = 0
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
            if res.n_feasible < 10:
                break
            c = res.costs
            spreads.append(np.percentile(c, 90, axis=0) - np.percentile(c, 10, axis=0))
            # per style: the spread of each weighted term over its 10 % cheapest candidates,
            # the ones in contention for its choice
            total = c @ weights.T
            k = max(2, len(c) // 10)
            near.append(
                np.stack(
                    [
                        np.ptp(c[np.argsort(total[:, s])[:k]] * weights[s], axis=0)
                        for s in range(len(STYLES))
                    ]
                )
            )
            if res.choices["default"] is not None:
                chosen.append(c[res.choices["default"]])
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
    ch = np.median(np.stack(chosen), axis=0)
    nr = np.median(np.stack(near), axis=0)  # (styles, terms)
    print(f"{steps} planning steps from {len(files)} files; all five styles chose the same")
    print(f"candidate at {100.0 * same / steps:.1f} % of them")
    print("raw: median over steps of the term of default's choice, and of its 10th-90th")
    print("percentile spread over all candidates; per style: median spread (max - min) of the")
    print("weighted term over the style's 10 % cheapest candidates")
    head = f"{'term':<28}{'chosen':>8}{'p10-p90':>9}" + "".join(f"{s[:8]:>9}" for s in STYLES)
    print(head)
    for j, term in enumerate(COST_TERMS):
        cells = "".join(f"{nr[k, j]:>9.3f}" for k in range(len(STYLES)))
        print(f"{term:<28}{ch[j]:>8.3f}{med[j]:>9.3f}{cells}")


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


# ---------------------------------------------------------------------------------- rollout
def _rollout_one(args: tuple[str, Any]) -> tuple[str, str | None, list[tuple]]:
    from stylevla.dataset.rows import rollout_rows
    from stylevla.planner.frenet import peak_lateral_acceleration
    from stylevla.scenarios.load import ScenarioError, load_episodes

    path, config = args
    try:
        episodes, _ = load_episodes(Path(path))
        out = []
        for ep in episodes[:1]:
            rows, _ = rollout_rows(ep, config)
            for r in rows:
                f = np.asarray(r["future"], dtype=float)
                heading = np.concatenate([[0.0], np.unwrap(f[:, 5])])
                v = np.concatenate([[r["ego_history"][-1][3]], f[:, 3]])
                peak = float(peak_lateral_acceleration(v[None], heading[None])[0]) * 0.2  # 2 Hz
                gaps = {k: g for k, g in r["style_gap"].items() if g is not None}
                out.append(
                    (r["scenario_id"], r["style"], f[:, 3].mean(), r["features"][4], peak, gaps)
                )
        return path, None, out
    except (ScenarioError, ValueError, RuntimeError) as exc:
        return path, str(exc).splitlines()[0][:100], []


def rollout(
    files: list[Path],
    a_lat: float,
    workers: int,
    samples: int,
    velocities: int | None = None,
    end_times: int = 4,
) -> None:
    """Plan FILES closed-loop (first planning problem each) without writing a dataset and print
    Table II (all states), per-pair same-choice shares (all and unambiguous states), ambiguous
    share and |v²κ| per style; ``samples``, ``velocities`` and ``end_times`` are the planner's
    sampling grid (``build --samples --velocities --end-times``)."""
    import multiprocessing as mp

    from stylevla.dataset.ambiguity import is_ambiguous
    from stylevla.planner.frenet import PlannerConfig, VehicleParams

    config = PlannerConfig(
        samples=samples,
        velocities=velocities,
        n_end_times=end_times,
        vehicle=VehicleParams(a_lat_max=a_lat),
    )
    with mp.Pool(workers) as pool:
        results = pool.map(_rollout_one, [(str(f), config) for f in files], chunksize=1)
    rows = [r for _, err, rs in results if err is None for r in rs]
    failed = [(Path(p).name, err) for p, err, _ in results if err is not None]
    print(
        f"a_lat_max = {a_lat:g} m/s², grid {'x'.join(map(str, config.grid_sizes()))}: "
        f"{len(rows)} states from "
        f"{len(files) - len(failed)} files"
    )
    for name, err in failed:
        print(f"  failed {name}: {err}")
    amb = [is_ambiguous(g) for *_, g in rows]
    print(f"ambiguous: {100.0 * np.mean(amb):.1f} %")
    print(
        f"{'style':<10}{'n':>6}{'v mean':>8}{'j rms':>8}{'|v²κ| p50':>10}{'p95':>7}{'max':>7}{'>4 %':>6}{'>6 %':>6}"
    )
    for s in STYLES:
        v = np.array([r[2] for r in rows if r[1] == s])
        j = np.array([r[3] for r in rows if r[1] == s])
        lat = np.array([r[4] for r in rows if r[1] == s])
        if not len(v):
            continue
        print(
            f"{s:<10}{len(v):>6}{v.mean():>8.2f}{j.mean():>8.3f}{np.median(lat):>10.2f}"
            f"{np.percentile(lat, 95):>7.2f}{lat.max():>7.2f}{100 * np.mean(lat > 4):>6.1f}"
            f"{100 * np.mean(lat > 6):>6.1f}"
        )
    for label, subset in (
        ("all", rows),
        ("unambiguous", [r for r, a in zip(rows, amb, strict=True) if not a]),
    ):
        same: dict[tuple[str, str], list[bool]] = defaultdict(list)
        for _, style, *_, gaps in subset:
            for other, g in gaps.items():
                a, b = sorted((style, other), key=STYLES.index)
                same[(a, b)].append(g < 1e-6)
        print(
            f"same choice % ({label} states): "
            + " ".join(
                f"{a[:3]}/{b[:3]}={100 * np.mean(same[(a, b)]):.0f}"
                for a, b in itertools.combinations(STYLES, 2)
                if same[(a, b)]
            )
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
    ro = sub.add_parser("rollout")
    ro.add_argument("files", nargs="+", type=Path)
    ro.add_argument("--a-lat-max", type=float, default=4.0)
    ro.add_argument("--workers", type=int, default=2)
    ro.add_argument("--samples", type=int, default=400, help="planner candidates per step")
    ro.add_argument("--velocities", type=int, default=None, help="target velocities per end time")
    ro.add_argument("--end-times", type=int, default=4, help="end times per step")
    args = parser.parse_args()
    if args.cmd == "costs":
        files = [p for a in args.files for p in (sorted(a.glob("*.xml")) if a.is_dir() else [a])]
        cost_scales(files, args.max_steps)
    elif args.cmd == "rollout":
        files = [p for a in args.files for p in (sorted(a.glob("*.xml")) if a.is_dir() else [a])]
        rollout(files, args.a_lat_max, args.workers, args.samples, args.velocities, args.end_times)
    elif args.cmd == "families":
        families(args.data_dir, args.tol)
    else:
        latacc(args.data_dir)


if __name__ == "__main__":
    main()
