"""``stylevla render``: draw every instance of a dataset in the requested views.

Design: one task per shard (one scenario file). A worker loads the scenario once, builds one
renderer per view for its map (the renderers cache the map's geometry), draws every instance,
checks each frame (black, blank, nearly uniform, ego off the road) and writes the PNGs it keeps
atomically to ``renders/{view}/<instance_id>.png``; then it rewrites the shard with the relative
paths filled in. Encoding happens in the worker, so PNG compression runs in parallel. A rerun skips
frames whose PNG already exists, so a killed run continues where it stopped. ``kept_only``
(``--kept-only``) draws only the conformance-kept instances — the ones the default export uses,
about a fifth of a build — and leaves the others' paths empty; a later run without it draws the
rest (``export --all`` and ``--recovery-filter all`` need them). Backends: the native
rasterizer or commonroad-io's MPRenderer for BEV; the native moderngl renderer or a CARLA server
for FPV.
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pyarrow as pa

VIEWS = ("bev", "fpv")
BEV_BACKENDS = ("native", "mprenderer")
FPV_BACKENDS = ("native", "carla")


@dataclass(frozen=True)
class RenderConfig:
    """Which views to draw and with which backend (``backend`` applies where it can)."""

    views: tuple[str, ...] = VIEWS
    backend: str = "native"
    carla_host: str = "127.0.0.1"
    carla_port: int = 2000
    #: draw only the conformance-kept instances (what the default export uses); a later run
    #: without it draws the rest and keeps these (frames that exist are skipped)
    kept_only: bool = False

    def backend_for(self, view: str) -> str:
        allowed = BEV_BACKENDS if view == "bev" else FPV_BACKENDS
        return self.backend if self.backend in allowed else "native"


@dataclass
class ShardOutcome:
    key: str
    rendered: Counter = field(default_factory=Counter)
    existing: Counter = field(default_factory=Counter)
    not_kept: Counter = field(default_factory=Counter)  # left undrawn by ``kept_only``
    rejected: dict[str, dict[str, str]] = field(default_factory=dict)  # view -> id -> reason
    error: str = ""
    seconds: float = 0.0


def parse_views(text: str) -> tuple[str, ...]:
    views = tuple(v.strip().lower() for v in text.split(",") if v.strip())
    unknown = [v for v in views if v not in VIEWS]
    if unknown or not views:
        raise ValueError(f"unknown view(s) {unknown}; choose from {', '.join(VIEWS)}")
    return views


def _renderers(episode, config: RenderConfig) -> dict[str, Callable]:
    """One draw function per view for this episode's map."""
    from stylevla.render.scene import scenario_seed

    out: dict[str, Callable] = {}
    network = episode.scenario.lanelet_network
    for view in config.views:
        backend = config.backend_for(view)
        if view == "bev" and backend == "native":
            from stylevla.render.bev import BevRenderer

            out[view] = BevRenderer(network).render
        elif view == "bev":
            from stylevla.render.bev import render_bev_mprenderer

            out[view] = render_bev_mprenderer
        elif backend == "native":
            from stylevla.render.fpv import FpvRenderer

            out[view] = FpvRenderer(network, scenario_seed(episode.scenario_id)).render
        else:  # CARLA replays whole episodes; see render_fpv_with_carla
            continue
    return out


def render_shard(key: str, file: str, data_dir: str, config: RenderConfig) -> ShardOutcome:
    """Render one shard's instances (runs in a worker); never raises."""
    from stylevla.dataset.store import DatasetStore, atomic_write_bytes
    from stylevla.render.png import encode_png
    from stylevla.render.quality import check_frame
    from stylevla.render.scene import scene_for_instance
    from stylevla.scenarios.load import load_episodes

    start = time.perf_counter()
    outcome = ShardOutcome(key=key)
    store = DatasetStore(data_dir)
    try:
        table = store.read_shard(store.shard_path(key))
        if table.num_rows == 0:
            return outcome
        rows = table.to_pylist()
        horizon = float(rows[0]["horizon_s"])
        episodes = {
            e.planning_problem_id: e
            for e in load_episodes(Path(file), source=rows[0]["source"], horizon_s=horizon)[0]
        }
        draw: dict[int, dict[str, Callable]] = {}
        paths = {v: [r[f"{v}_path"] or "" for r in rows] for v in VIEWS}
        views = [v for v in config.views if config.backend_for(v) != "carla"]
        for i, row in enumerate(rows):
            episode = episodes[row["planning_problem_id"]]
            scene = None
            for view in views:
                rel = f"renders/{view}/{row['instance_id']}.png"
                if (Path(data_dir) / rel).exists():
                    paths[view][i] = rel
                    outcome.existing[view] += 1
                    continue
                if config.kept_only and not row["kept"]:
                    paths[view][i] = ""
                    outcome.not_kept[view] += 1
                    continue
                if scene is None:
                    scene = scene_for_instance(episode, row)
                pp_id = row["planning_problem_id"]
                if pp_id not in draw:  # one renderer set per map, built on first use
                    draw[pp_id] = _renderers(episode, config)
                fns = draw[pp_id]
                img = fns[view](scene)
                problem = check_frame(img, scene)
                if problem:
                    outcome.rejected.setdefault(view, {})[row["instance_id"]] = problem
                    paths[view][i] = ""
                    continue
                atomic_write_bytes(Path(data_dir) / rel, encode_png(img))
                paths[view][i] = rel
                outcome.rendered[view] += 1
        for view in VIEWS:
            col = table.schema.get_field_index(f"{view}_path")
            table = table.set_column(col, f"{view}_path", pa.array(paths[view], pa.string()))
        if table.to_pylist() != rows:
            store.write_table(key, table)
    except Exception as exc:  # one broken shard must not stop the batch; record why
        outcome.error = f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"
    outcome.seconds = time.perf_counter() - start
    return outcome


def _run_local(tasks, data_dir: str, config: RenderConfig, workers: int) -> Iterator[ShardOutcome]:
    if workers <= 0:
        for key, file in tasks:
            yield render_shard(key, file, data_dir, config)
        return
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed

    with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn")) as pool:
        futures = {pool.submit(render_shard, k, f, data_dir, config): k for k, f in tasks}
        for fut in as_completed(futures):
            try:
                yield fut.result()
            except Exception as exc:
                yield ShardOutcome(key=futures[fut], error=f"worker failed: {exc!r}")


@dataclass
class RenderSummary:
    rendered: Counter = field(default_factory=Counter)
    existing: Counter = field(default_factory=Counter)
    not_kept: Counter = field(default_factory=Counter)  # left undrawn by ``kept_only``
    rejected: Counter = field(default_factory=Counter)  # (view, reason) -> n
    errors: list[tuple[str, str]] = field(default_factory=list)
    seconds: float = 0.0


def render_dataset(
    data_dir: Path,
    config: RenderConfig,
    workers: int = 1,
    on_progress: Callable[[ShardOutcome, int, int], None] | None = None,
) -> RenderSummary:
    """Render every done shard of ``data_dir``; writes ``renders/quality.json`` with the counts.
    ``ValueError`` (before anything is written) when it has no planned instances;
    ``store.FolderInUse`` when a build or another render holds the folder (both rewrite its
    shards: the one that came second would overwrite the other's frame paths)."""
    from stylevla.dataset.store import build_lock

    with build_lock(data_dir, holder="render"):
        return _render_dataset(Path(data_dir), config, workers, on_progress)


def _render_dataset(
    data_dir: Path,
    config: RenderConfig,
    workers: int,
    on_progress: Callable[[ShardOutcome, int, int], None] | None,
) -> RenderSummary:
    from stylevla.dataset.store import DatasetStore, atomic_write_json

    store = DatasetStore(data_dir)
    manifest = store.load_manifest()
    tasks = [
        (key, entry["file"])
        for key, entry in sorted(manifest.get("scenarios", {}).items())
        if entry.get("status") == "done"
        and entry.get("n_instances", 0) > 0
        and store.has_shard(key)
    ]
    if not tasks:  # nothing to do: write nothing (no renders/quality.json) and say so
        raise ValueError(f"{data_dir} has no planned instances to render; build it first")
    replayer = None
    if config.backend_for("fpv") == "carla" and "fpv" in config.views:
        from stylevla.render.carla import CarlaReplayer

        # fails fast, with how to start a server, before any work is done
        replayer = CarlaReplayer(config.carla_host, config.carla_port)
    summary = RenderSummary()
    quality_path = data_dir / "renders" / "quality.json"
    quality: dict[str, Any] = {"rejected": {}}
    start = time.perf_counter()
    for i, outcome in enumerate(_run_local(tasks, str(data_dir), config, workers), 1):
        summary.rendered.update(outcome.rendered)
        summary.existing.update(outcome.existing)
        summary.not_kept.update(outcome.not_kept)
        for view, ids in outcome.rejected.items():
            for iid, reason in ids.items():
                summary.rejected[(view, reason)] += 1
                quality["rejected"][f"{view}/{iid}"] = reason
        if outcome.error:
            summary.errors.append((outcome.key, outcome.error))
        if on_progress is not None:
            on_progress(outcome, i, len(tasks))
    if replayer is not None:
        with replayer:
            for key, file in tasks:
                outcome = render_fpv_with_carla(
                    replayer, key, file, data_dir, kept_only=config.kept_only
                )
                summary.rendered.update(outcome.rendered)
                summary.existing.update(outcome.existing)
                summary.not_kept.update(outcome.not_kept)
                for iid, reason in outcome.rejected.get("fpv", {}).items():
                    summary.rejected[("fpv", reason)] += 1
                    quality["rejected"][f"fpv/{iid}"] = reason
                if outcome.error:
                    summary.errors.append((outcome.key, outcome.error))
    summary.seconds = time.perf_counter() - start
    quality["counts"] = {
        "rendered": dict(summary.rendered),
        "already_rendered": dict(summary.existing),
        "not_kept": dict(summary.not_kept),
        "rejected": {f"{v}/{r}": n for (v, r), n in sorted(summary.rejected.items())},
    }
    quality["rejected"] = dict(sorted(quality["rejected"].items()))
    atomic_write_json(quality_path, quality)
    return summary


def render_fpv_with_carla(
    replayer, key: str, file: str, data_dir: Path, kept_only: bool = False
) -> ShardOutcome:
    """FPV frames of one shard replayed in a running CARLA server (the paper's path).

    The lanelet network is converted to OpenDRIVE with commonroad-scenario-designer, loaded into
    the server, and every episode is replayed step by step; frames pass the same quality checks.
    ``kept_only`` replays only the conformance-kept instances.
    """
    from stylevla.dataset.store import DatasetStore
    from stylevla.render.carla import convert_to_opendrive, group_by_time
    from stylevla.scenarios.load import load_episodes

    outcome = ShardOutcome(key=key)
    store = DatasetStore(data_dir)
    start = time.perf_counter()
    try:
        table = store.read_shard(store.shard_path(key))
        rows = table.to_pylist()
        if not rows:
            return outcome
        xodr = convert_to_opendrive(
            Path(file), Path(data_dir) / "renders" / "opendrive" / f"{key}.xodr"
        )
        replayer.load_map(xodr)
        episodes = load_episodes(
            Path(file), source=rows[0]["source"], horizon_s=float(rows[0]["horizon_s"])
        )[0]
        out_dir = Path(data_dir) / "renders" / "fpv"
        done: dict[str, str] = {}
        for episode in episodes:
            ep_rows = [r for r in rows if r["planning_problem_id"] == episode.planning_problem_id]
            if kept_only:
                outcome.not_kept["fpv"] += sum(not r["kept"] for r in ep_rows)
                ep_rows = [r for r in ep_rows if r["kept"]]
            result = replayer.replay(episode, group_by_time(ep_rows), out_dir=out_dir)
            for iid in result.written:
                done[iid] = f"renders/fpv/{iid}.png"
                outcome.rendered["fpv"] += 1
            for iid in result.existing:
                done[iid] = f"renders/fpv/{iid}.png"
                outcome.existing["fpv"] += 1
            for iid, reason in result.rejected.items():
                outcome.rejected.setdefault("fpv", {})[iid] = reason
        paths = [done.get(r["instance_id"], "") for r in rows]
        col = table.schema.get_field_index("fpv_path")
        table = table.set_column(col, "fpv_path", pa.array(paths, pa.string()))
        store.write_table(key, table)
    except Exception as exc:
        outcome.error = f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"
    outcome.seconds = time.perf_counter() - start
    return outcome
