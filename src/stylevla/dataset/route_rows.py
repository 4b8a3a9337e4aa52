"""The route section's facts for every instance of a built dataset, from the files it was built from.

Design: instances store no route (the Parquet contract is unchanged, so every dataset built before
keeps working); ``export --route`` computes it when it is asked for. Each scenario of the
manifest is loaded again from the file the build planned (its SHA-256 checked against the
manifest's), each planning problem's ``RouteGeometry`` is built as the planner builds it, and each
instance's route is read at its frame (the ego centre and heading the instance was recorded at)
and its current speed — the same numbers the planner aimed at when it chose the instance's
future. A scenario whose file is gone, changed or no longer loads is recorded with its reason and
its instances get no route (the export leaves them out and counts them), the others go on.
Scenarios are processed in ``workers`` processes.
"""

from __future__ import annotations

import os
from collections import defaultdict
from collections.abc import Callable, Iterable, Mapping
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from stylevla.dataset.store import DatasetStore

#: The instance columns the route of an instance is computed from.
ROUTE_COLUMNS = ("instance_id", "planning_problem_id", "source_sha256", "frame", "ego_history")


def _scenario_routes(
    task: tuple[str, str, str, float, list[Mapping[str, Any]]],
) -> tuple[str, dict[str, dict[str, Any]], str]:
    """(key, instance_id → route row, reason) of one scenario's instances."""
    from stylevla.scenarios.load import file_sha256, load_episodes
    from stylevla.scenarios.route_ahead import RouteGeometry

    key, file, sha, horizon_s, rows = task
    path = Path(file)
    try:
        if not path.is_file():
            return key, {}, f"source file not found: {file}"
        if sha and file_sha256(path) != sha:
            return key, {}, f"source file changed since the build (SHA-256 differs): {file}"
        episodes, _ = load_episodes(path, horizon_s=horizon_s)
    except Exception as exc:  # a file the build planned must load; say why it no longer does
        return key, {}, f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"
    geometry = {ep.planning_problem_id: RouteGeometry(ep, horizon_s) for ep in episodes}
    out: dict[str, dict[str, Any]] = {}
    missing = 0
    for row in rows:
        geo = geometry.get(int(row["planning_problem_id"]))
        if geo is None:
            missing += 1
            continue
        frame = row["frame"]
        v = float(row["ego_history"][-1][3])
        out[row["instance_id"]] = geo.ahead(
            float(frame["x0"]), float(frame["y0"]), float(frame["theta0"]), v
        ).to_row()
    reason = f"{missing} instance(s) of a planning problem that no longer loads" if missing else ""
    return key, out, reason


def route_by_instance(
    data_dir: str | os.PathLike[str],
    rows: Iterable[Mapping[str, Any]] | None = None,
    workers: int = 1,
    on_progress: Callable[[int, int], None] | None = None,
) -> tuple[dict[str, dict[str, Any]], dict[str, str]]:
    """Instance id → ``{"speed", "points"}`` (``RouteAhead.to_row``) for ``rows`` (instance
    rows with at least ``ROUTE_COLUMNS``; None: every instance of ``data_dir``, read from its
    store), and scenario key → reason for the scenarios whose instances got none.
    ``on_progress(i, n)`` follows each scenario."""
    store = DatasetStore(data_dir)
    manifest = store.load_manifest()
    horizon_s = float(manifest.get("config", {}).get("horizon_s", 3.0))
    files = {
        str(entry.get("sha256", "")): (key, str(entry["file"]))
        for key, entry in manifest["scenarios"].items()
        if entry.get("status") == "done" and entry.get("file")
    }
    if rows is None:
        rows = store.read_instances(columns=list(ROUTE_COLUMNS)).to_pylist()
    by_sha: dict[str, list[Mapping[str, Any]]] = defaultdict(list)
    failures: dict[str, str] = {}
    for row in rows:
        sha = str(row["source_sha256"])
        if sha in files:
            by_sha[sha].append(row)
        else:
            failures[f"sha256:{sha[:10]}"] = "no scenario of the manifest has this file hash"
    tasks = [(*files[sha], sha, horizon_s, group) for sha, group in by_sha.items()]
    routes: dict[str, dict[str, Any]] = {}

    def record(i: int, result: tuple[str, dict[str, dict[str, Any]], str]) -> None:
        key, out, reason = result
        routes.update(out)
        if reason:
            failures[key] = reason
        if on_progress is not None:
            on_progress(i + 1, len(tasks))

    if workers <= 1 or len(tasks) <= 1:
        for i, task in enumerate(tasks):
            record(i, _scenario_routes(task))
    else:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            for i, result in enumerate(pool.map(_scenario_routes, tasks, chunksize=4)):
                record(i, result)
    return routes, failures
