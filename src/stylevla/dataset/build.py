"""``stylevla build``: scenarios -> closed-loop rollouts -> Parquet shards -> conformance filter.

Design: one task per scenario file. A task loads the file, rolls out every planning problem for
every style and writes the scenario's shard as a hidden pending file; the parent process alone
publishes a shard (rename) and records it in the manifest and ``failures.jsonl``, so whatever
stops a build (a kill, SIGTERM, SIGINT) leaves no shard the manifest does not know. Tasks run in
supervised worker processes (``dataset/pool.py``: a wall-clock limit and a memory cap per
scenario, a clean stop on SIGTERM / SIGINT) or on Ray (a given cluster, or a local one) with the
same function; ``synthetic:N`` files are generated in the same workers first. One build per
output folder at a time (``store.build_lock``). Inputs are planned once: files with the same
content (the shard key ends with its hash) or the same scenario id as an earlier one are skipped
with the name of the first. Rerunning the same command skips scenarios the manifest lists as
done; a folder written by another ``BUILD_VERSION`` is rebuilt from scratch rather than mixed.
When every task is finished, the per-style MCD filters are fitted and written into the shards.
"""

from __future__ import annotations

import contextlib
import functools
import gc
import hashlib
import itertools
import os
import signal
import threading
import time
import traceback
import warnings
from collections import Counter
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass, field
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

from stylevla.dataset.pool import (
    NO_LIMITS,
    TRACEBACK_CHARS,
    Limits,
    TaskFailed,
    run_on_ray,
    run_supervised,
)
from stylevla.styles import STYLES

if TYPE_CHECKING:
    from stylevla.planner.frenet import PlannerConfig

SYNTHETIC_PREFIX = "synthetic:"
BUNDLED = "bundled"

#: Version of what a build writes for given inputs and settings, recorded in the manifest. A build
#: on a folder of another version replans everything (old shards removed) instead of mixing.
#: 1 (no field): the first. 2: ego history before the episode start in time order (it was
#: stored newest first), reference path extended 20 m behind its start and kinks of the route
#: smoothed (both gave "outside of projection domain"), each content / scenario id planned once.
#: 3: one ego footprint (4.508 × 1.61 m, stylevla.constants) for the occlusion model and the
#: synthetic generator too (they used 4.5 × 1.8), headings wrapped to (−π, π].
#: 4: real files: the ego's own recording removed from the obstacles, time steps that
#: disagree with the trajectories corrected (SinD 0.1 → 0.5 s, some highD 0.1 → 0.2 s),
#: routes in the ego's direction, candidates from a state partly off the road may regain it
#: within 1 s (synthetic scenarios plan as before).
#: 5: h15's synthetic situations and speed limits. Recovery rollouts (``--recovery K``,
#: ``planner.recovery``) did not change it: with K = 0 a build writes the same bytes as before;
#: K > 0 is recorded in the manifest's config, so a folder resumes only with the same K (another
#: K is refused as other settings) and a K = 0 folder never gets recovery rows mixed in.
BUILD_VERSION = 5
#: The recovery "driver" that is no model: the rollout's executed ticks get DART's seeded noise
#: (``planner.recovery``), as in a build without drivers, so ``--recovery-driver noise`` mixes
#: noise rollouts and model-driven ones in one folder (DAgger on top of DART's data); rollout k's
#: noise is that of rollout k of a driverless build with the same seed.
NOISE_DRIVER = "noise"
#: Default wall-clock limit per scenario file [s] and memory cap per worker process [GiB]. The
#: slowest real files of the corpus take about a minute on a loaded 2-core machine; a worker
#: holds about 250 MB.
DEFAULT_TIME_LIMIT_S = 600.0
DEFAULT_MEMORY_CAP_GIB = 4.0


class BuildError(ValueError):
    """Arguments or a folder a build cannot start with; the message is the one-line reason and
    nothing has been written."""


class BuildStopped(Exception):
    """The build was stopped by a signal; everything recorded so far is kept and resumable."""

    def __init__(self, signum: int, done: int) -> None:
        self.signum = signum
        self.done = done
        name = signal.Signals(signum).name
        super().__init__(
            f"stopped by {name}: {done} scenarios recorded this run; "
            "rerun the same command to resume"
        )


class RecoveryDrivers(Protocol):
    """What drives recovery rollouts instead of the noise when ``BuildConfig.recovery_drivers``
    names models: ``drive.dagger.MODEL_DRIVERS``, handed to ``build_dataset`` by its caller
    (the CLI), so the build itself knows nothing of models, renderers or prompts."""

    def check(self, spec: str, view: str) -> None:
        """Raise ``ValueError`` with a one-line reason when ``spec`` cannot drive."""

    def __call__(
        self, episode, spec: str, view: str, styles: tuple[str, ...], planner_config, seed: int
    ) -> tuple[dict[str, Any], Any, Any]:
        """Per style the tick executor of one rollout (``planner.rollout.Perturbation``, with a
        ``summary()`` for the manifest), the planner the rollout must use, and an object to
        ``close()`` after it."""


@dataclass(frozen=True)
class BuildConfig:
    """Everything that determines the instances of a dataset (recorded in the manifest)."""

    styles: tuple[str, ...] = STYLES
    horizon_s: float = 3.0
    samples: int = 400
    #: target velocities per end time (``PlannerConfig.velocities``; None: the square grid)
    velocities: int | None = None
    #: end times sampled over the horizon (``PlannerConfig.n_end_times``; None: its 4)
    end_times: int | None = None
    seed: int = 0
    occlusion: bool = True
    #: How the planner foresees the other road users (``PlannerConfig.prediction``): "log"
    #: (their recorded futures) or "constant-velocity" (their present moved on, as a model
    #: that reads the prompt can foresee them).
    prediction: str = "log"
    #: Its headway [s] (``PlannerConfig.prediction_headway_s``), recorded with it.
    prediction_headway_s: float = 1.0
    #: Recovery rollouts per planning problem (``planner.recovery``): K more rollouts of every
    #: style with noise in the executed motion, the planner labelling each state reached.
    recovery: int = 0
    #: Models that drive the recovery rollouts instead of the noise (DAgger: the model drives,
    #: the planner labels every state; ``RecoveryDrivers``), as evaluation model specs
    #: (``compact:RUN_DIR``, ...): rollout k is driven by driver (k - 1) mod n, so the drivers of
    #: successive DAgger iterations collect into one folder; ``NOISE_DRIVER`` ("noise") in the
    #: list makes its rollouts DART's. Empty: DART noise for all.
    recovery_drivers: tuple[str, ...] = ()
    #: The view the recovery drivers are shown (bev or fpv).
    recovery_view: str = "bev"

    def recovery_driver(self, k: int) -> str | None:
        """What drives rollout ``k``: driver (k - 1) mod n of ``recovery_drivers`` (a model spec
        or ``NOISE_DRIVER``), None for the clean rollout (k = 0) and in a build without drivers
        (DART's noise)."""
        if k == 0 or not self.recovery_drivers:
            return None
        return self.recovery_drivers[(k - 1) % len(self.recovery_drivers)]

    def model_drivers(self) -> tuple[str, ...]:
        """The recovery drivers that are models (``recovery_drivers`` without ``NOISE_DRIVER``),
        in order, each once."""
        return tuple(dict.fromkeys(d for d in self.recovery_drivers if d != NOISE_DRIVER))

    def __post_init__(self) -> None:
        self.planner_config()  # a bad sampling grid fails here, not in every worker
        if self.recovery < 0:
            raise ValueError(f"recovery must be >= 0 rollouts, got {self.recovery}")
        if isinstance(self.recovery_drivers, str):
            raise TypeError("recovery_drivers is a tuple of model specs, not one string")
        if self.recovery_drivers and self.recovery < len(self.recovery_drivers):
            raise ValueError(
                f"{len(self.recovery_drivers)} recovery drivers need at least as many recovery "
                f"rollouts (--recovery K, K >= {len(self.recovery_drivers)}), got {self.recovery}"
            )

    def planner_config(self) -> PlannerConfig:
        """The ``planner.frenet.PlannerConfig`` every rollout of this build plans with."""
        from stylevla.planner.frenet import PlannerConfig

        return PlannerConfig(
            horizon_s=self.horizon_s,
            samples=self.samples,
            velocities=self.velocities,
            n_end_times=PlannerConfig.n_end_times if self.end_times is None else self.end_times,
            occlusion=self.occlusion,
            prediction=self.prediction,
            prediction_headway_s=self.prediction_headway_s,
        )

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        d["styles"] = list(self.styles)
        for key in ("velocities", "end_times"):  # unset: the manifest is the same as before
            if d[key] is None:
                del d[key]
        if self.prediction == "log":  # the manifest of a build without it is the same as before
            del d["prediction"], d["prediction_headway_s"]
        if not self.recovery:  # the manifest of a build without them is the same as before
            del d["recovery"]
        if self.recovery_drivers:
            d["recovery_drivers"] = list(self.recovery_drivers)
        else:  # nor that of a DART build
            del d["recovery_drivers"], d["recovery_view"]
        return d


@dataclass(frozen=True)
class ScenarioTask:
    """One scenario file to process; ``key`` names its shard (file-name safe, unique)."""

    key: str
    file: str
    source: str
    sha256: str = ""
    scenario_id: str | None = None


@dataclass
class ScenarioOutcome:
    """What a task reports back to the parent process."""

    key: str
    file: str
    status: str  # "done" | "failed"
    n_instances: int = 0
    instances_per_style: dict[str, int] = field(default_factory=dict)
    #: Instances of recovery rollouts (included in ``n_instances``).
    n_recovery: int = 0
    episodes: list[dict[str, Any]] = field(default_factory=list)
    problem_failures: list[tuple[int, str]] = field(default_factory=list)
    reason: str = ""
    #: Traceback of an unexpected error (``failures.jsonl`` keeps it beside the one-line reason).
    traceback: str = ""
    seconds: float = 0.0
    scenario_id: str = ""
    sha256: str = ""
    source_attribute: str = ""  # the file's own ``source`` (where its traffic comes from)
    notes: list[str] = field(default_factory=list)  # what the loader corrected in the file
    ego_records: dict[str, list[int]] = field(default_factory=dict)  # problem -> obstacle ids


def _shard_key(path: Path, digest: str) -> str:
    safe = "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in path.stem)
    return f"{safe}-{digest[:10]}"


def _header_scenario_id(path: Path) -> str | None:
    """The scenario id commonroad-io will give the file, read from its root tag alone (None if
    the file does not start like CommonRoad XML)."""
    import xml.etree.ElementTree as ET

    from commonroad.scenario.scenario import ScenarioID

    try:
        for _, elem in ET.iterparse(path, events=("start",)):
            bid = elem.get("benchmarkID")
            version = elem.get("commonRoadVersion") or "2020a"
            with warnings.catch_warnings():  # "Not a valid scenario ID": the loader says it too
                warnings.simplefilter("ignore")
                return str(ScenarioID.from_benchmark_id(bid, version)) if bid else None
    except Exception:
        return None
    return None


def bundled_scenarios() -> list[Path]:
    """The real CommonRoad scenarios shipped with the package (BSD-3, commonroad-io)."""
    root = resources.files("stylevla") / "data" / "scenarios"
    return sorted(Path(str(p)) for p in root.iterdir() if str(p).endswith(".xml"))


# ------------------------------------------------------------------ scenario arguments
@dataclass(frozen=True)
class _Files:
    """Files of one argument, with the ``source`` label their instances get."""

    paths: tuple[Path, ...]
    source: str


@dataclass(frozen=True)
class _Synthetic:
    """``synthetic:N[:SEED]``."""

    spec: str
    n: int
    seed: int


def parse_specs(specs: list[str], seed: int = 0) -> tuple[list, list[tuple[str, str]]]:
    """Check the CLI scenario arguments without writing anything.

    Returns the usable ones (files found, synthetic requests) in order, and (spec, reason) for
    the rest: a missing path, a file not named ``.xml``, a folder without ``.xml`` files,
    ``synthetic:`` without integers.
    """
    usable: list = []
    problems: list[tuple[str, str]] = []
    for spec in specs:
        if spec.startswith(SYNTHETIC_PREFIX):
            parts = spec[len(SYNTHETIC_PREFIX) :].split(":")
            try:
                if len(parts) > 2:
                    raise ValueError
                n = int(parts[0])
                syn_seed = int(parts[1]) if len(parts) > 1 and parts[1] else seed
                if n < 1 or syn_seed < 0:
                    raise ValueError
            except ValueError:
                problems.append(
                    (spec, "expected synthetic:N[:SEED] with integers N >= 1, SEED >= 0")
                )
                continue
            usable.append(_Synthetic(spec, n, syn_seed))
        elif spec == BUNDLED:
            usable.append(_Files(tuple(bundled_scenarios()), "commonroad"))
        else:
            path = Path(spec)
            if path.is_dir():
                files = tuple(sorted(path.rglob("*.xml")))
                if files:
                    usable.append(_Files(files, "commonroad"))
                else:
                    problems.append((spec, "folder contains no .xml files"))
            elif path.is_file() and path.suffix.lower() != ".xml":
                problems.append((spec, "not a CommonRoad .xml file"))
            elif path.is_file():
                usable.append(_Files((path,), "commonroad"))
            else:
                problems.append((spec, "no such file or folder"))
    return usable, problems


def generate_synthetic(
    request: _Synthetic,
    out_dir: Path,
    workers: int = 0,
    limits: Limits = NO_LIMITS,
    should_stop: Callable[[], bool] = lambda: False,
    on_generated: Callable[[int, int], None] | None = None,
) -> tuple[list[Path], list[tuple[str, str]]]:
    """Write the XML files of ``synthetic:N:SEED`` into ``out_dir`` in ``workers`` processes
    (0: here); returns the files in index order and (name, reason) for scenarios that failed."""
    from stylevla.scenarios.synth import write_synthetic_scenario

    fn = functools.partial(write_synthetic_scenario, seed=request.seed, out_dir=out_dir)
    if workers <= 0:
        results: Iterator = ((i, fn(i)) for i in range(request.n) if not should_stop())
    else:
        results = run_supervised(fn, range(request.n), workers, limits, should_stop)
    paths: dict[int, Path] = {}
    problems = []
    for done, (index, result) in enumerate(results, 1):
        if isinstance(result, TaskFailed):
            problems.append((f"{request.spec} scenario {index}", result.reason))
        else:
            paths[index] = Path(result)
        if on_generated is not None:
            on_generated(done, request.n)
    return [paths[i] for i in sorted(paths)], problems


def resolve_scenarios(
    specs: list[str],
    data_dir: Path,
    seed: int = 0,
    limit: int | None = None,
    workers: int = 0,
    limits: Limits = NO_LIMITS,
    should_stop: Callable[[], bool] = lambda: False,
    on_generated: Callable[[int, int], None] | None = None,
    planned: dict[str, dict[str, Any]] | None = None,
) -> tuple[list[ScenarioTask], list[tuple[str, str]]]:
    """Turn CLI scenario arguments into tasks; unusable arguments come back as (spec, reason).

    ``specs``: XML files, folders (searched recursively for ``*.xml``), ``synthetic:N[:SEED]``
    (N procedural scenarios written to ``DATA_DIR/synthetic`` by ``workers`` processes) or
    ``bundled``. A file with the same content as an earlier one, or with the same content or
    scenario id as a scenario ``planned`` lists as done (the manifest's entries), is not a task:
    it comes back as a problem naming the first copy. Files of the same scenario id and other
    content stay tasks (``build_dataset`` plans them one after another until one succeeds).
    """
    usable, problems = parse_specs(specs, seed)
    by_sha: dict[str, str] = {}
    by_id: dict[str, str] = {}
    own_key: dict[str, str] = {}
    for key, entry in (planned or {}).items():
        if entry.get("status") != "done":
            continue
        if entry.get("sha256"):
            by_sha.setdefault(entry["sha256"], entry.get("file", key))
            own_key[entry["sha256"]] = key
        if entry.get("scenario_id"):
            by_id.setdefault(entry["scenario_id"], entry.get("file", key))
    tasks: list[ScenarioTask] = []

    def add(path: Path, source: str) -> None:
        try:
            digest = hashlib.sha256(path.read_bytes()).hexdigest()
        except OSError as exc:
            problems.append((str(path), f"cannot read file ({exc.strerror})"))
            return
        key = _shard_key(path, digest)
        if own_key.get(digest) == key:  # this very file, planned before: resume skips it
            by_sha[digest] = str(path)
            tasks.append(ScenarioTask(key=key, file=str(path), source=source, sha256=digest))
            return
        if digest in by_sha and Path(by_sha[digest]).resolve() == path.resolve():
            return  # the same file named twice (e.g. a folder and a file in it)
        if digest in by_sha:
            problems.append(
                (str(path), f"duplicate: same content as {by_sha[digest]} (planned once)")
            )
            return
        scenario_id = _header_scenario_id(path)
        if scenario_id is not None and scenario_id in by_id:
            first = by_id[scenario_id]
            where = "an earlier version of this file" if first == str(path) else first
            problems.append((str(path), f"duplicate: scenario id {scenario_id} already in {where}"))
            return
        by_sha[digest] = str(path)
        tasks.append(
            ScenarioTask(
                key=key, file=str(path), source=source, sha256=digest, scenario_id=scenario_id
            )
        )

    for item in usable:
        if should_stop():
            break
        if isinstance(item, _Synthetic):
            files, failed = generate_synthetic(
                item, Path(data_dir) / "synthetic", workers, limits, should_stop, on_generated
            )
            problems.extend(failed)
            for p in files:
                add(p, "synthetic")
        else:
            for p in item.paths:
                add(p, item.source)
    if limit is not None:
        tasks = tasks[:limit]
    return tasks, problems


def run_scenario(
    task: ScenarioTask,
    config: BuildConfig,
    data_dir: str,
    drivers: RecoveryDrivers | None = None,
) -> ScenarioOutcome:
    """Process one scenario file (runs in a worker) and write its pending shard; never raises
    an ``Exception`` (a signal's ``BaseException`` passes).

    Each planning problem is rolled out clean for every style, then ``config.recovery`` times
    with noise (``planner.recovery``; rollout k's seed is ``recovery_seed(config.seed, scenario
    id, problem id, k)``) or, with ``config.recovery_drivers``, driven by driver (k - 1) mod n
    through ``drivers`` (``RecoveryDrivers``; the rollout's seed picks its commands; a
    ``NOISE_DRIVER`` entry keeps that rollout's noise), each with
    a fresh planner as the clean one. The recovery rollouts' episode summaries carry
    ``recovery`` (k) and ``recovery_seed``; a driven one also the model's ticks and the
    interventions (``drive.dagger.ModelDriver.summary``)."""
    from stylevla.dataset.rows import rollout_rows
    from stylevla.dataset.store import DatasetStore
    from stylevla.planner.recovery import recovery_seed
    from stylevla.scenarios.load import ScenarioError, load_episodes

    start = time.perf_counter()
    outcome = ScenarioOutcome(key=task.key, file=task.file, status="failed", sha256=task.sha256)
    gc_was_enabled = gc.isenabled()
    gc.disable()  # the planner allocates many short-lived objects; collect once per scenario
    try:
        episodes, outcome.problem_failures = load_episodes(
            Path(task.file), source=task.source, horizon_s=config.horizon_s
        )
        outcome.scenario_id = episodes[0].scenario_id
        outcome.source_attribute = str(getattr(episodes[0].scenario, "source", "") or "")
        outcome.notes = sorted({n for ep in episodes for n in ep.notes})
        outcome.ego_records = {
            str(ep.planning_problem_id): list(ep.ego_record_ids)
            for ep in episodes
            if ep.ego_record_ids
        }
        planner_config = config.planner_config()
        rows: list[dict] = []
        for episode in episodes:
            for k in range(config.recovery + 1):  # k = 0: the clean rollout
                seed = (
                    recovery_seed(config.seed, episode.scenario_id, episode.planning_problem_id, k)
                    if k
                    else None
                )
                executors, planner, resources_ = None, None, None
                spec = config.recovery_driver(k)
                if spec not in (None, NOISE_DRIVER):
                    if drivers is None:
                        raise ValueError("a recovery driver is named but no drivers were given")
                    executors, planner, resources_ = drivers(
                        episode, spec, config.recovery_view, config.styles, planner_config, seed
                    )
                try:
                    ep_rows, summaries = rollout_rows(
                        episode, planner_config, config.styles, planner,
                        recovery=(k, seed) if k else None, drivers=executors,
                    )  # fmt: skip
                finally:
                    if resources_ is not None:
                        resources_.close()
                rows.extend(ep_rows)
                tag = {"recovery": k, "recovery_seed": seed} if k else {}
                if spec == NOISE_DRIVER:  # beside driven rollouts: say which is noise
                    tag["driver"] = NOISE_DRIVER
                outcome.episodes.extend(
                    {**asdict(s), **tag, **(executors[s.style].summary() if executors else {})}
                    for s in summaries
                )
                if k:
                    outcome.n_recovery += len(ep_rows)
        DatasetStore(data_dir).write_pending_shard(task.key, rows)
        outcome.status = "done"
        outcome.n_instances = len(rows)
        outcome.instances_per_style = dict(Counter(r["style"] for r in rows))
    except ScenarioError as exc:
        outcome.reason = str(exc)
    except Exception as exc:  # one broken scenario must not stop the batch; record why
        outcome.reason = (
            f"unexpected {type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"
        )
        outcome.traceback = traceback.format_exc()[-TRACEBACK_CHARS:]
    finally:
        if gc_was_enabled:
            gc.enable()
        gc.collect()
    outcome.seconds = time.perf_counter() - start
    return outcome


def warm_up() -> None:
    """Prepare a worker process: import what ``run_scenario`` needs (seconds per process), so
    that start-up does not count against the time limit of its first scenario, then freeze the
    objects alive now (``gc.freeze``). ``run_scenario`` ends with a full collection; without
    the freeze each one walks the ~140,000 objects of the imported modules (about 0.15 s per
    scenario, 7 % of a real-corpus build), with it only what the scenario left (milliseconds).
    For worker processes only: frozen objects are never collected."""
    import commonroad_route_planner.reference_path_planner
    import commonroad_route_planner.route_planner  # noqa: F401
    import frenetix  # noqa: F401

    import stylevla.dataset.rows
    import stylevla.dataset.store
    import stylevla.planner.occlusion
    import stylevla.planner.rollout
    import stylevla.scenarios.road  # noqa: F401

    gc.collect()
    gc.freeze()


_WARM = False


def _run_scenario_ray(
    task: ScenarioTask, config: BuildConfig, data_dir: str, drivers: RecoveryDrivers | None
) -> ScenarioOutcome:
    """``run_scenario`` in a Ray worker, which runs ``warm_up`` before its first task."""
    global _WARM
    if not _WARM:
        warm_up()
        _WARM = True
    return run_scenario(task, config, data_dir, drivers)


# ------------------------------------------------------------------ stopping on signals
class _Interrupt(BaseException):
    """Raised by the signal handler inside an in-process task (``workers=0``)."""


class _Stop:
    """Set by SIGTERM / SIGINT; polled by the executors between results."""

    def __init__(self) -> None:
        self.signum: int | None = None
        self.interrupt_now = False  # an in-process task is running: raise at once

    def __call__(self) -> bool:
        return self.signum is not None


@contextlib.contextmanager
def _stop_on_signals(stop: _Stop) -> Iterator[None]:
    """Route SIGTERM and SIGINT to ``stop`` for the duration (main thread only). SIGINT is taken
    even where the shell set it to be ignored (a background job); a second signal raises
    ``KeyboardInterrupt`` at once."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, frame) -> None:
        if stop.signum is not None:
            raise KeyboardInterrupt
        stop.signum = signum
        if stop.interrupt_now:
            raise _Interrupt

    previous = {s: signal.signal(s, handler) for s in (signal.SIGTERM, signal.SIGINT)}
    try:
        yield
    finally:
        for s, h in previous.items():
            signal.signal(s, h)


# ------------------------------------------------------------------ executors
def _failed(task: ScenarioTask, reason: str, trace: str = "") -> ScenarioOutcome:
    return ScenarioOutcome(
        key=task.key,
        file=task.file,
        status="failed",
        reason=reason,
        sha256=task.sha256,
        traceback=trace,
    )


def _run_local(
    tasks: list[ScenarioTask],
    config: BuildConfig,
    data_dir: str,
    workers: int,
    limits: Limits,
    stop: _Stop,
    drivers: RecoveryDrivers | None = None,
) -> Iterator[ScenarioOutcome]:
    from stylevla.dataset.store import DatasetStore

    if workers <= 0:  # in this process, without limits: for debugging and profiling
        for t in tasks:
            if stop():
                return
            stop.interrupt_now = True
            try:
                outcome = run_scenario(t, config, data_dir, drivers)
            except _Interrupt:
                return
            finally:
                stop.interrupt_now = False
            yield outcome
        return
    store = DatasetStore(data_dir)
    fn = functools.partial(run_scenario, config=config, data_dir=data_dir, drivers=drivers)
    for index, result in run_supervised(
        fn,
        tasks,
        workers,
        limits,
        should_stop=stop,
        on_kill=lambda i, _reason: store.discard_pending(tasks[i].key),
        initializer=warm_up,
    ):
        if isinstance(result, TaskFailed):
            yield _failed(tasks[index], result.reason, result.traceback)
        else:
            yield result


def _run_ray(
    tasks: list[ScenarioTask],
    config: BuildConfig,
    data_dir: str,
    workers: int,
    address: str | None,
    limits: Limits,
    stop: _Stop,
    drivers: RecoveryDrivers | None = None,
) -> Iterator[ScenarioOutcome]:
    """The scenarios as Ray tasks (``pool.run_on_ray``: the time limit counted from submission,
    memory left to Ray's own monitor)."""
    for task, outcome, reason in run_on_ray(
        _run_scenario_ray,
        tasks,
        (config, data_dir, drivers),
        workers=workers,
        address=address,
        time_s=limits.time_s,
        should_stop=stop,
        unit="scenario",
    ):
        yield outcome if reason is None else _failed(task, reason)


# ------------------------------------------------------------------ the build
@dataclass
class BuildSummary:
    """Totals of one ``build`` call, for the console and for tests."""

    done: int = 0
    skipped_existing: int = 0
    failed: list[tuple[str, str]] = field(default_factory=list)
    instances: int = 0
    instances_per_style: Counter = field(default_factory=Counter)
    #: Instances of recovery rollouts (included in ``instances``).
    recovery_instances: int = 0
    seconds: float = 0.0
    filter_summary: dict[str, Any] = field(default_factory=dict)
    rebuilt: tuple[int, int] | None = None  # (old build version, shards removed)


def build_dataset(
    specs: list[str],
    data_dir: Path,
    config: BuildConfig,
    workers: int = 1,
    executor: str = "local",
    ray_address: str | None = None,
    limit: int | None = None,
    on_progress: Callable[[ScenarioOutcome | None, int, int], None] | None = None,
    time_limit_s: float | None = DEFAULT_TIME_LIMIT_S,
    memory_cap_gib: float | None = DEFAULT_MEMORY_CAP_GIB,
    on_generated: Callable[[int, int], None] | None = None,
    drivers: RecoveryDrivers | None = None,
) -> BuildSummary:
    """Build (or resume) a dataset in ``data_dir`` from ``specs``; see the module docstring.

    Raises ``BuildError`` (nothing written) when no argument is usable or the folder holds other
    settings, ``store.FolderInUse`` when another build holds the folder, and ``BuildStopped``
    after SIGTERM / SIGINT (what was recorded is kept). ``on_progress(None, 0, n)`` announces the
    planning of ``n`` scenarios, then ``on_progress(outcome, i, n)`` follows each;
    ``on_generated(i, n)`` follows each synthetic file written. The limits apply to every task in
    a worker process (``workers`` >= 1); None switches one off. ``drivers`` drive the recovery
    rollouts when ``config.recovery_drivers`` names models (``RecoveryDrivers``; required then).
    """
    from stylevla.dataset.conformance import apply_filter
    from stylevla.dataset.store import DatasetStore, build_lock

    if executor not in ("local", "ray"):
        raise BuildError(f"unknown executor {executor!r}; choose local or ray")
    data_dir = Path(data_dir)
    usable, bad = parse_specs(specs, config.seed)
    if not usable:
        reasons = "; ".join(f"{spec}: {reason}" for spec, reason in bad)
        raise BuildError(f"no usable scenarios ({reasons})")
    for spec in config.model_drivers():  # a bad spec stops the build before anything is written
        if drivers is None:
            raise BuildError(
                f"--recovery-driver {spec}: no drivers given to build_dataset "
                "(pass drivers=stylevla.drive.dagger.MODEL_DRIVERS)"
            )
        try:
            drivers.check(spec, config.recovery_view)
        except (ValueError, TypeError, OSError) as exc:
            raise BuildError(f"--recovery-driver {spec}: {exc}") from None
    store = DatasetStore(data_dir)
    manifest = store.load_manifest()
    previous = manifest.get("config") or {}
    if previous and previous != config.to_json():
        raise BuildError(
            f"{data_dir} was built with other settings ({previous}); "
            "use a new --out folder, or the same options to resume"
        )
    limits = Limits(
        time_s=time_limit_s,
        memory_bytes=None if memory_cap_gib is None else int(memory_cap_gib * 2**30),
    )
    stop = _Stop()
    summary = BuildSummary()
    with build_lock(data_dir), _stop_on_signals(stop):
        store.discard_pending()  # what a killed build left
        manifest = store.load_manifest()
        old_version = manifest.get("build_version", 1 if manifest.get("config") else BUILD_VERSION)
        if old_version != BUILD_VERSION:
            summary.rebuilt = (old_version, store.remove_shards())
            with contextlib.suppress(FileNotFoundError):
                store.failures_path.unlink()
        store.update_manifest(
            config=config.to_json(),
            extra={"build_version": BUILD_VERSION},
            reset_scenarios=summary.rebuilt is not None,
        )
        planned = store.load_manifest()["scenarios"]
        tasks, problems = resolve_scenarios(
            specs,
            data_dir,
            seed=config.seed,
            limit=limit,
            workers=max(0, min(workers, os.cpu_count() or 1)),
            limits=limits,
            should_stop=stop,
            on_generated=on_generated,
            planned=planned,
        )
        for spec, reason in problems:
            store.record_failure(spec, reason)
            summary.failed.append((spec, reason))
        pending = [t for t in tasks if not store.scenario_done(t.key)]
        summary.skipped_existing = len(tasks) - len(pending)
        ids = {
            e["scenario_id"]: (k, e["file"])
            for k, e in planned.items()
            if e.get("status") == "done" and e.get("scenario_id")
        }
        start = time.perf_counter()
        if on_progress is not None and not stop():
            on_progress(None, 0, len(pending))
        n_recorded = 0
        remaining = pending
        while remaining and not stop():
            # one round plans the first untried file of each scenario id; a file whose id another
            # file has planned by then is a duplicate, one whose id is still being tried waits
            this_round, later, trying = [], [], set()
            for t in remaining:
                if t.scenario_id is not None and t.scenario_id in ids:
                    first = ids[t.scenario_id][1]
                    outcome = _failed(
                        t, f"duplicate: scenario id {t.scenario_id} already in {first}"
                    )
                    outcome.scenario_id = t.scenario_id
                    this_round.append(outcome)
                elif t.scenario_id is not None and t.scenario_id in trying:
                    later.append(t)
                else:
                    trying.add(t.scenario_id)
                    this_round.append(t)
            skipped = [o for o in this_round if isinstance(o, ScenarioOutcome)]
            to_plan = [t for t in this_round if isinstance(t, ScenarioTask)]
            if executor == "ray":
                outcomes = _run_ray(
                    to_plan, config, str(data_dir), workers, ray_address, limits, stop, drivers
                )
            else:
                outcomes = _run_local(
                    to_plan, config, str(data_dir), workers, limits, stop, drivers
                )
            for outcome in itertools.chain(skipped, outcomes):
                _record(store, outcome, summary, ids)
                n_recorded += 1
                if on_progress is not None:
                    on_progress(outcome, n_recorded, len(pending))
                if stop():
                    break
            outcomes.close()
            remaining = later
        summary.seconds = time.perf_counter() - start
        if stop():
            store.discard_pending()
            raise BuildStopped(stop.signum, summary.done)
        if store.read_instances(columns=["style"]).num_rows:
            summary.filter_summary = apply_filter(data_dir, seed=config.seed)
    return summary


def _record(
    store, outcome: ScenarioOutcome, summary: BuildSummary, ids: dict[str, tuple[str, str]]
) -> None:
    """Publish a finished scenario's shard and record it (manifest, failures, summary).

    ``ids``: scenario id -> (shard key, file) of the scenarios done; a second shard with the same
    scenario id (the same instance ids) is never published.
    """
    if outcome.status == "done":
        first = ids.get(outcome.scenario_id)
        if first is not None and first[0] != outcome.key:
            outcome.status = "failed"
            outcome.reason = f"duplicate: scenario id {outcome.scenario_id} already in {first[1]}"
        else:
            try:
                store.publish_shard(outcome.key)
            except OSError as exc:
                outcome.status = "failed"
                outcome.reason = f"shard not found after planning ({exc.strerror})"
        if outcome.status != "done":
            store.discard_pending(outcome.key)
            outcome.n_instances = 0
            outcome.n_recovery = 0
            outcome.instances_per_style = {}
    for pp_id, reason in outcome.problem_failures:
        store.record_failure(f"{outcome.file}#planning_problem={pp_id}", reason)
    if outcome.status == "done":
        ids[outcome.scenario_id] = (outcome.key, outcome.file)
        summary.done += 1
        summary.instances += outcome.n_instances
        summary.recovery_instances += outcome.n_recovery
        summary.instances_per_style.update(outcome.instances_per_style)
    else:
        store.record_failure(outcome.file, outcome.reason, outcome.traceback)
        summary.failed.append((outcome.file, outcome.reason))
    store.update_manifest(
        scenario=(
            outcome.key,
            {
                "status": outcome.status,
                "file": outcome.file,
                "n_instances": outcome.n_instances,
                "episodes": outcome.episodes,
                "reason": outcome.reason,
                "sha256": outcome.sha256,
                "scenario_id": outcome.scenario_id,
                "source_attribute": outcome.source_attribute,
                "notes": outcome.notes,
                "ego_records": outcome.ego_records,
                # only in recovery builds (a K = 0 manifest is as before)
                **({"n_recovery": outcome.n_recovery} if outcome.n_recovery else {}),
            },
        )
    )
