"""``stylevla drive``: every episode of the scenarios, every style, one model — resumable, parallel.

```
DRIVE_DIR/ drive_meta.json (model, settings, config, sessions) · episodes.jsonl (one line per
           driven episode) · failures.jsonl · metrics.json · report.md ·
           animations/<episode_id>.gif · synthetic/ (the synthetic:N files)
```
Design: the scenario arguments are the ones ``build`` takes, resolved by the same function
(``dataset.build.resolve_scenarios``: files, folders, ``bundled``, ``synthetic:N[:SEED]`` written
to ``DRIVE_DIR/synthetic``, duplicates once). One task per (file, planning problem, style), id
``{scenario_id}__{planning_problem_id}__{style}`` (the planning problems read from the file's XML
without loading it). A task drives the episode (``loop.drive_episode``), drives the planner of
the same style in the same loop as the reference when the model is not that planner itself
(``planner:commanded``: its progress is what the model's progress is compared with, its driving
features are the style order's reference), computes the metrics and writes the episode's
animation; the parent appends the task's one JSON line to ``episodes.jsonl`` (one write, flushed
and synced: a kill loses at most the line being written, a torn last line is dropped on reading).
A rerun skips every id already in ``episodes.jsonl``; a DRIVE_DIR belongs to one model and one
configuration (another is refused). Tasks run in supervised worker processes
(``dataset.pool``: a time limit per episode, a memory cap, the policy built once per worker
before its first task) or on Ray; a task that fails (an unusable planning problem, a worker
killed over a limit, an endpoint that does not answer) is a line in ``failures.jsonl`` with its
reason and is tried again by a rerun. SIGTERM / SIGINT stop the run cleanly. ``metrics.json``
and ``report.md`` are rewritten from ``episodes.jsonl`` at the end of every run.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import os
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any

from stylevla.styles import STYLES

if TYPE_CHECKING:  # the loop's modules are heavy; the folder checks import this one for its names
    from stylevla.drive.loop import DriveConfig

META_NAME = "drive_meta.json"
EPISODES_NAME = "episodes.jsonl"
FAILURES_NAME = "failures.jsonl"
METRICS_NAME = "metrics.json"
REPORT_NAME = "report.md"
ANIMATIONS_DIR = "animations"
#: Default wall-clock limit per episode task [s] and memory cap per worker [GiB].
DEFAULT_TIME_LIMIT_S = 600.0
DEFAULT_MEMORY_CAP_GIB = 4.0
#: The closed loop's reference driver.
REFERENCE_MODEL = "planner:commanded"
#: The options the planner's driving depends on (the view, the command's wording, the seed of
#: the paraphrases and the animations do not change it).
PLANNER_FIELDS = ("agents", "tracker", "horizon_s", "max_seconds", "samples", "occlusion")
#: Decimals of the driven states kept in an episode line.
TRAJECTORY_DECIMALS = 4


class DriveError(ValueError):
    """Arguments or a DRIVE_DIR a run cannot start with (nothing written); one-line reason."""


@dataclass(frozen=True)
class DriveTask:
    """One episode to drive."""

    id: str
    file: str
    source: str
    planning_problem_id: int
    style: str
    #: the planner reference's block, when read from a ``--reference`` DRIVE_DIR
    reference: dict[str, Any] | None = None


@dataclass(frozen=True)
class DriveSpec:
    """What every task of a run shares: the model, its options, the configuration."""

    model: str
    config: DriveConfig
    drive_dir: str
    runner_options: dict[str, Any] = field(default_factory=dict)


@dataclass
class DriveSummary:
    """Totals of one ``drive`` call (console, tests)."""

    driven: int = 0
    skipped_existing: int = 0
    failed: list[tuple[str, str]] = field(default_factory=list)
    seconds: float = 0.0
    metrics: dict[str, Any] = field(default_factory=dict)
    stopped: int | None = None


def _now() -> str:
    return datetime.now(UTC).isoformat(timespec="seconds")


# ------------------------------------------------------------------ reading DRIVE_DIR
def read_episodes(drive_dir: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """The complete lines of ``episodes.jsonl`` (``eval.run``'s JSONL reader: a torn last line
    and undecodable lines are skipped); the last line per id wins."""
    from stylevla.eval.run import read_prediction_lines

    by_id = {r["id"]: r for r in read_prediction_lines(Path(drive_dir) / EPISODES_NAME)}
    return list(by_id.values())


def read_meta(drive_dir: str | os.PathLike[str]) -> dict[str, Any]:
    path = Path(drive_dir) / META_NAME
    return json.loads(path.read_text(encoding="utf-8")) if path.is_file() else {}


def _append_line(path: Path, record: dict[str, Any]) -> None:
    """Append one JSON line in one write, flushed and synced."""
    line = (json.dumps(record, ensure_ascii=False) + "\n").encode("utf-8")
    fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        os.write(fd, line)
        os.fsync(fd)
    finally:
        os.close(fd)


def _clean_torn_line(path: Path) -> None:
    """Drop a torn last line (a killed run's) so appended lines start on a fresh line."""
    if not path.is_file():
        return
    data = path.read_bytes()
    if data and not data.endswith(b"\n"):
        from stylevla.dataset.store import atomic_write_bytes

        atomic_write_bytes(path, data[: data.rfind(b"\n") + 1])


# ------------------------------------------------------------------ tasks
def planning_problem_ids(path: str | os.PathLike[str]) -> list[int]:
    """The planning problem ids of a CommonRoad file, read from its XML alone."""
    import xml.etree.ElementTree as ET

    ids = []
    for _, elem in ET.iterparse(path, events=("start",)):
        if elem.tag == "planningProblem" and elem.get("id") is not None:
            try:
                ids.append(int(elem.get("id")))
            except ValueError:
                continue
    return sorted(set(ids))


def make_tasks(
    specs: list[str],
    drive_dir: Path,
    styles: tuple[str, ...],
    seed: int = 0,
    limit: int | None = None,
    workers: int = 0,
) -> tuple[list[DriveTask], list[tuple[str, str]]]:
    """Tasks for the scenario arguments (``build``'s, see the module docstring) and (spec or
    file, reason) for what cannot be driven."""
    from stylevla.dataset.build import _header_scenario_id, resolve_scenarios

    scenario_tasks, problems = resolve_scenarios(
        specs, drive_dir, seed=seed, limit=limit, workers=workers
    )
    tasks: list[DriveTask] = []
    for st in scenario_tasks:
        path = Path(st.file)
        try:
            pp_ids = planning_problem_ids(path)
        except Exception as exc:
            problems.append((st.file, f"cannot read CommonRoad XML ({type(exc).__name__}: {exc})"))
            continue
        if not pp_ids:
            problems.append((st.file, "file has no planning problem"))
            continue
        scenario_id = st.scenario_id or _header_scenario_id(path) or path.stem
        for pp in pp_ids:
            for style in styles:
                tasks.append(
                    DriveTask(f"{scenario_id}__{pp}__{style}", st.file, st.source, pp, style)
                )
    return tasks, problems


# ------------------------------------------------------------------ the worker
_WORKER: dict[str, Any] = {}


def _worker_policy(spec: DriveSpec):
    """The run's policy and the planner reference, built once per process."""
    from stylevla.drive.planner_runner import COMMANDED, PlannerPolicy
    from stylevla.drive.policy import make_policy

    if _WORKER.get("spec") != (spec.model, repr(spec.runner_options)):
        _WORKER.clear()
        planner_config = spec.config.planner_config()
        own = spec.config.planner_config(spec.config.planner_prediction)
        _WORKER["spec"] = (spec.model, repr(spec.runner_options))
        _WORKER["policy"] = make_policy(spec.model, own, **spec.runner_options)
        _WORKER["reference"] = (
            None
            if spec.model == f"planner:{COMMANDED}" and own == planner_config
            else PlannerPolicy(COMMANDED, planner_config)
        )
    return _WORKER["policy"], _WORKER["reference"]


def _release_worker() -> None:
    """Close and forget this process's policies and renderers."""
    for key in ("policy", "reference"):
        policy = _WORKER.get(key)
        if policy is not None:
            policy.close()
    views = _WORKER.get("views")
    if views is not None:
        views.close()
    _WORKER.clear()


def init_worker(spec: DriveSpec) -> None:
    """Build the policy before the first task (so loading a model does not count against the
    first episode's time limit), and import the loop's modules."""
    import stylevla.drive.metrics  # noqa: F401

    _worker_policy(spec)


def _episodes(file: str, source: str, horizon_s: float):
    """The file's episodes by planning problem id, and the failures (cached for the last file)."""
    from stylevla.scenarios.load import load_episodes

    key = (file, source, horizon_s)
    if _WORKER.get("file") != key:
        _WORKER.pop("views", None)
        episodes, failures = load_episodes(Path(file), source=source, horizon_s=horizon_s)
        _WORKER["file"] = key
        _WORKER["episodes"] = ({e.planning_problem_id: e for e in episodes}, dict(failures))
    return _WORKER["episodes"]


def _views(episode):
    from stylevla.drive.loop import Views

    views = _WORKER.get("views")
    if views is None or views.network is not episode.scenario.lanelet_network:
        if views is not None:
            views.close()
        views = Views(episode)
        _WORKER["views"] = views
    return views


def drive_task(task: DriveTask, spec: DriveSpec) -> dict[str, Any]:
    """Drive one episode and return its line (runs in a worker). Raises with a one-line reason
    when the planning problem cannot be driven."""
    from stylevla.drive.loop import DriveConfig, drive_episode, driven_array
    from stylevla.scenarios.load import ScenarioError

    start = time.perf_counter()
    config = spec.config
    policy, reference_policy = _worker_policy(spec)
    episodes, failures = _episodes(task.file, task.source, config.horizon_s)
    episode = episodes.get(task.planning_problem_id)
    if episode is None:
        raise ScenarioError(failures.get(task.planning_problem_id, "planning problem not found"))
    views = _views(episode)
    result = drive_episode(episode, policy, task.style, config, views)
    if task.reference is not None:
        reference = dict(task.reference)
    elif reference_policy is None:
        reference = reference_block(result)
    else:
        ref_config = DriveConfig(**{**config.to_json(), "animate": False})
        reference = reference_block(
            drive_episode(episode, reference_policy, task.style, ref_config, views)
        )
    from stylevla.drive.metrics import episode_metrics

    metrics = episode_metrics(result, reference["progress_m"])
    animation = None
    if result.animation is not None:
        rel = f"{ANIMATIONS_DIR}/{task.id}.gif"
        result.animation.save(Path(spec.drive_dir) / rel)
        animation = rel
    driven = driven_array(result.states)
    return {
        "id": task.id,
        "scenario_id": episode.scenario_id,
        "planning_problem_id": episode.planning_problem_id,
        "style": task.style,
        "file": task.file,
        "source": episode.source,
        "model": policy.name,
        "view": config.view,
        "agents": config.agents,
        "tracker": config.tracker,
        "command": result.command,
        "end_reason": result.end_reason,
        "start_step": int(result.states[0].time_step),
        "end_step": int(result.states[-1].time_step),
        "reactive_agents": result.reactive_agents,
        "agents_left_log": result.agents_left_log,
        "collision": result.collision,
        "metrics": metrics,
        "reference": reference,
        "ticks": result.ticks,
        "trajectory": [[round(float(v), TRAJECTORY_DECIMALS) for v in row] for row in driven],
        "animation": animation,
        "seconds": round(time.perf_counter() - start, 3),
    }


def reference_block(result) -> dict[str, Any]:
    """What an episode line keeps of the planner reference's drive of the same episode."""
    from stylevla.drive.loop import driven_array
    from stylevla.drive.metrics import clearances, route_progress, style_features

    driven = driven_array(result.states)
    s = route_progress(result.episode.reference_path, driven[:, 1:3])
    return {
        "model": REFERENCE_MODEL,
        "end_reason": result.end_reason,
        "goal_reached": result.end_reason == "goal",
        "collision": result.collision is not None,
        "at_fault_collision": bool(result.collision and result.collision["at_fault"]),
        "off_road": result.end_reason == "off_road",
        "progress_m": float(s[-1] - s[0]),
        "features": style_features(driven, clearances(driven, result.table)),
    }


def reference_from_line(line: dict[str, Any]) -> dict[str, Any]:
    """The same block from an episode line of a ``planner:commanded`` DRIVE_DIR (its own
    metrics are what ``reference_block`` computes of its drive)."""
    m = line["metrics"]
    return {
        "model": REFERENCE_MODEL,
        "end_reason": line["end_reason"],
        "goal_reached": m["goal_reached"],
        "collision": m["collision"],
        "at_fault_collision": m["at_fault_collision"],
        "off_road": m["off_road"],
        "progress_m": m["progress_m"],
        "features": m["features"],
    }


def load_references(
    reference_dir: str | os.PathLike[str], config: DriveConfig
) -> dict[str, dict[str, Any]]:
    """Episode id → reference block of a ``planner:commanded`` DRIVE_DIR driven with the same
    ``PLANNER_FIELDS`` as ``config``; ``DriveError`` for any other folder."""
    reference_dir = Path(reference_dir)
    meta = read_meta(reference_dir)
    if meta.get("model") != REFERENCE_MODEL:
        raise DriveError(
            f"--reference {reference_dir}: not a {REFERENCE_MODEL} drive run "
            f"(it holds {meta.get('model')!r})"
        )
    mine = {k: v for k, v in config.to_json().items() if k in PLANNER_FIELDS}
    theirs = {k: v for k, v in (meta.get("config") or {}).items() if k in PLANNER_FIELDS}
    if mine != theirs:
        raise DriveError(
            f"--reference {reference_dir} was driven with other settings ({meta.get('config')})"
        )
    out = {}
    for line in read_episodes(reference_dir):
        block = reference_from_line(line)
        block["from"] = str(reference_dir)
        out[line["id"]] = block
    return out


def _task_or_reason(task: DriveTask, spec: DriveSpec) -> dict[str, Any]:
    """``drive_task``, or ``{"id", "failed": reason}`` for an exception (never raises an
    ``Exception``)."""
    from stylevla.scenarios.load import ScenarioError

    try:
        return drive_task(task, spec)
    except ScenarioError as exc:
        return {"id": task.id, "failed": str(exc)}
    except Exception as exc:
        text = str(exc).splitlines()[0] if str(exc) else ""
        return {"id": task.id, "failed": f"{type(exc).__name__}: {text}"[:500]}


# ------------------------------------------------------------------ executors
def _run_local(tasks, spec, workers, limits, stop) -> Iterator[dict[str, Any]]:
    from stylevla.dataset.pool import TaskFailed, run_supervised

    if workers <= 0:
        for t in tasks:
            if stop():
                return
            yield _task_or_reason(t, spec)
        return
    fn = functools.partial(_task_or_reason, spec=spec)
    for index, result in run_supervised(
        fn,
        tasks,
        workers,
        limits,
        should_stop=stop,
        initializer=functools.partial(init_worker, spec),
    ):
        if isinstance(result, TaskFailed):
            yield {"id": tasks[index].id, "failed": result.reason}
        else:
            yield result


def _run_ray(tasks, spec, workers, address, limits, stop) -> Iterator[dict[str, Any]]:
    """The episodes as Ray tasks (``pool.run_on_ray``: the time limit counted from submission)."""
    from stylevla.dataset.pool import run_on_ray

    for task, result, reason in run_on_ray(
        _task_or_reason,
        tasks,
        (spec,),
        workers=workers,
        address=address,
        time_s=limits.time_s,
        should_stop=stop,
        unit="episode",
    ):
        yield result if reason is None else {"id": task.id, "failed": reason}


# ------------------------------------------------------------------ the run
def _check_meta(drive_dir: Path, model: str, config: DriveConfig) -> dict[str, Any]:
    meta = read_meta(drive_dir)
    if meta:
        if meta.get("model") != model:
            raise DriveError(
                f"{drive_dir} holds episodes of {meta.get('model')!r}, not {model!r}; use another --out"
            )
        if meta.get("config") != config.to_json():
            raise DriveError(
                f"{drive_dir} was driven with other settings ({meta.get('config')}); use another "
                "--out, or the same options to resume"
            )
    return meta


def drive(
    specs: list[str],
    model: str,
    drive_dir: str | os.PathLike[str],
    config: DriveConfig | None = None,
    styles: tuple[str, ...] = STYLES,
    workers: int = 1,
    executor: str = "local",
    ray_address: str | None = None,
    limit: int | None = None,
    runner_options: dict[str, Any] | None = None,
    time_limit_s: float | None = DEFAULT_TIME_LIMIT_S,
    memory_cap_gib: float | None = DEFAULT_MEMORY_CAP_GIB,
    on_progress: Callable[[dict[str, Any] | None, int, int], None] | None = None,
    reference_dir: str | os.PathLike[str] | None = None,
) -> DriveSummary:
    """Drive every episode of ``specs`` × ``styles`` with ``model`` into ``drive_dir`` (module
    docstring). ``on_progress(None, 0, n)`` announces ``n`` episodes to drive, then
    ``on_progress(line, i, n)`` follows each finished one (``line["failed"]`` for a failure).
    Raises ``DriveError`` before writing anything when no argument is usable, the model cannot
    drive or the folder holds another run. ``reference_dir``: a ``planner:commanded`` DRIVE_DIR
    of the same configuration whose episodes are the reference instead of driving the planner
    again (an episode it lacks is driven as usual)."""
    from stylevla.dataset.build import _Stop, _stop_on_signals, parse_specs
    from stylevla.dataset.pool import Limits
    from stylevla.dataset.store import atomic_write_json
    from stylevla.drive.loop import DriveConfig
    from stylevla.eval.run import package_versions

    config = config or DriveConfig()

    if executor not in ("local", "ray"):
        raise DriveError(f"unknown executor {executor!r}; choose local or ray")
    drive_dir = Path(drive_dir)
    runner_options = dict(runner_options or {})
    usable, bad = parse_specs(specs, config.seed)
    if not usable:
        raise DriveError("no usable scenarios (" + "; ".join(f"{s}: {r}" for s, r in bad) + ")")
    from stylevla.drive.policy import EXPORT_ONLY

    if model in EXPORT_ONLY:
        raise DriveError(
            f"{model} answers from an export's logged planner futures, which a closed loop does "
            "not have; use planner:STYLE or planner:commanded as the reference"
        )
    spec = DriveSpec(model, config, str(drive_dir), runner_options)
    try:  # the model is built here once, so a bad spec or path stops the run before it starts
        policy, _ = _worker_policy(spec)
        runner = getattr(policy, "runner", None)
        if getattr(runner, "view", None):  # a compact model knows the view it was trained on
            from stylevla.compact.runner import check_view

            check_view(runner, config.view, "--view")
    except (ValueError, TypeError, OSError) as exc:
        _release_worker()
        raise DriveError(str(exc)) from None
    if workers > 0 or executor == "ray":
        _release_worker()  # the workers build their own
    references = {}
    if reference_dir is not None and model != REFERENCE_MODEL:
        references = load_references(reference_dir, config)
    old_meta = _check_meta(drive_dir, model, config)
    drive_dir.mkdir(parents=True, exist_ok=True)
    episodes_path = drive_dir / EPISODES_NAME
    _clean_torn_line(episodes_path)
    done = {r["id"] for r in read_episodes(drive_dir)}
    stop = _Stop()
    summary = DriveSummary()
    limits = Limits(
        time_s=time_limit_s,
        memory_bytes=None if memory_cap_gib is None else int(memory_cap_gib * 2**30),
    )
    with _stop_on_signals(stop):
        tasks, problems = make_tasks(
            specs, drive_dir, styles, config.seed, limit, max(0, min(workers, os.cpu_count() or 1))
        )
        for source, reason in problems:
            summary.failed.append((source, reason))
            _append_line(
                drive_dir / FAILURES_NAME, {"file": source, "reason": reason, "time": _now()}
            )
        todo = [
            dataclasses.replace(t, reference=references.get(t.id))
            for t in tasks
            if t.id not in done
        ]
        summary.skipped_existing = len(tasks) - len(todo)
        started = _now()
        meta = {
            "model": model,
            "settings": {k: v for k, v in runner_options.items() if "key" not in k.lower()},
            "config": config.to_json(),
            "styles": list(styles),
            "scenarios": list(specs),
            "reference_dir": None if reference_dir is None else str(reference_dir),
            "started": old_meta.get("started", started),
            "finished": None,
            "sessions": [
                *old_meta.get("sessions", []),
                {"started": started, "to_drive": len(todo)},
            ],
            "versions": package_versions(),
        }
        atomic_write_json(drive_dir / META_NAME, meta)
        if on_progress is not None:
            on_progress(None, 0, len(todo))
        t0 = time.perf_counter()
        if executor == "ray":
            results = _run_ray(todo, spec, workers, ray_address, limits, stop)
        else:
            results = _run_local(todo, spec, workers, limits, stop)
        for n, line in enumerate(results, 1):
            if "failed" in line:
                summary.failed.append((line["id"], line["failed"]))
                _append_line(
                    drive_dir / FAILURES_NAME,
                    {"id": line["id"], "reason": line["failed"], "time": _now()},
                )
            else:
                _append_line(episodes_path, line)
                summary.driven += 1
            if on_progress is not None:
                on_progress(line, n, len(todo))
            if stop():
                break
        results.close()
        summary.seconds = time.perf_counter() - t0
        meta["sessions"][-1].update(
            finished=_now(), driven=summary.driven, failed=len(summary.failed)
        )
        if stop():
            summary.stopped = stop.signum
            meta["sessions"][-1]["stopped_by"] = stop.signum
        else:
            meta["finished"] = meta["sessions"][-1]["finished"]
        atomic_write_json(drive_dir / META_NAME, meta)
        summary.metrics = evaluate_drive(drive_dir)
    _release_worker()
    return summary


def evaluate_drive(drive_dir: str | os.PathLike[str]) -> dict[str, Any]:
    """Write ``metrics.json`` and ``report.md`` of a DRIVE_DIR from its ``episodes.jsonl``."""
    from stylevla.dataset.store import atomic_write_json
    from stylevla.drive.report import drive_metrics, write_drive_report

    drive_dir = Path(drive_dir)
    metrics = drive_metrics(read_episodes(drive_dir), read_meta(drive_dir))
    atomic_write_json(drive_dir / METRICS_NAME, metrics)
    write_drive_report(drive_dir, metrics)
    return metrics
