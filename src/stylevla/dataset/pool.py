"""Supervised worker processes (and Ray tasks): a wall-clock limit and a memory cap per task, and a clean stop.

Design: ``concurrent.futures`` cannot kill one task of a pool (killing a worker breaks the whole
pool), so the parent runs its own workers. Each is a spawned process that reads tasks from a pipe,
runs ``fn(item)`` and sends the result back; an ``initializer`` (imports) runs before a
worker reports ready, so start-up never counts against a task's time. The parent waits on all pipes and process sentinels
with a short timeout; between waits it checks every busy worker's elapsed time and resident
memory (``/proc/<pid>/statm``), kills (SIGKILL) a worker over either limit, reports its task as a
``TaskFailed`` with the reason and starts a fresh worker. A worker that dies on its own is
reported the same way. Workers ignore SIGINT and SIGTERM (a Ctrl-C reaches the whole process
group; the parent decides) and die with the parent (``PR_SET_PDEATHSIG`` on Linux, elsewhere at
their next read of the pipe). When ``should_stop()`` turns true the parent kills every worker and
returns: results not yet yielded are dropped, so a caller has recorded exactly what it received.
Memory is polled, not limited by the kernel (``RLIMIT_AS`` counts reserved address space, which
numpy and thread arenas make several times the resident size): a worker may overshoot the cap by
what it allocates in one polling interval.

``run_on_ray`` is the same contract on Ray (``build`` and ``drive`` with ``--executor ray``): at
most ``workers`` tasks in flight, the time limit counted from submission (a task past it is
cancelled), failures yielded with their reason, a stop cancels what is pending.
"""

from __future__ import annotations

import contextlib
import ctypes
import multiprocessing as mp
import os
import signal
import sys
import time
import traceback
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from multiprocessing.connection import Connection, wait
from typing import Any

#: Seconds between checks of the workers' time and memory (and of ``should_stop``).
POLL_S = 0.2
_PAGE = os.sysconf("SC_PAGE_SIZE") if hasattr(os, "sysconf") else 4096


@dataclass(frozen=True)
class Limits:
    """Per-task limits; None switches one off."""

    time_s: float | None = None
    memory_bytes: int | None = None


NO_LIMITS = Limits()


@dataclass(frozen=True)
class TaskFailed:
    """A task that produced no result: killed over a limit, its worker died, or ``fn`` raised."""

    reason: str
    #: The worker's traceback when ``fn`` raised (the reason keeps only its first line).
    traceback: str = ""


#: How much of a traceback is kept (its end: the frames nearest the error).
TRACEBACK_CHARS = 4000


def rss_bytes(pid: int) -> int | None:
    """Resident memory of process ``pid`` (None where it cannot be read)."""
    try:
        with open(f"/proc/{pid}/statm", "rb") as fh:
            return int(fh.read().split()[1]) * _PAGE
    except (OSError, ValueError, IndexError):
        pass
    try:  # not Linux
        import psutil

        return int(psutil.Process(pid).memory_info().rss)
    except Exception:
        return None


def format_bytes(n: float) -> str:
    """``n`` bytes as GiB or MiB with one decimal."""
    return f"{n / 2**30:.1f} GiB" if n >= 2**30 else f"{n / 2**20:.0f} MiB"


def _die_with_parent() -> None:
    """Ask Linux to SIGKILL this process when its parent exits (best effort elsewhere)."""
    if not sys.platform.startswith("linux"):
        return
    with contextlib.suppress(Exception):
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG


def _worker_main(
    conn: Connection,
    fn: Callable[[Any], Any],
    parent_pid: int,
    initializer: Callable[[], None] | None,
) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    _die_with_parent()
    if os.getppid() != parent_pid:  # the parent died before the death signal was armed
        return
    if initializer is not None:
        with contextlib.suppress(Exception):  # a task that needs it will report the error
            initializer()
    try:
        conn.send(_READY)
    except (BrokenPipeError, OSError):
        return
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            return
        if msg is None:
            return
        index, item = msg
        try:
            result = fn(item)
        except BaseException as exc:  # report, never take the worker down silently
            first = str(exc).splitlines()[0] if str(exc) else ""
            result = TaskFailed(
                f"unexpected {type(exc).__name__}: {first}",
                traceback.format_exc()[-TRACEBACK_CHARS:],
            )
        try:
            conn.send((index, result))
        except (BrokenPipeError, OSError):
            return


_READY = "ready"


class _Worker:
    def __init__(self, ctx, fn: Callable[[Any], Any], initializer) -> None:
        self.conn, child = ctx.Pipe(duplex=True)
        self.process = ctx.Process(
            target=_worker_main, args=(child, fn, os.getpid(), initializer), daemon=True
        )
        self.process.start()
        child.close()
        self.ready = False
        self.task: int | None = None
        self.started = 0.0

    def give(self, index: int, item: Any) -> None:
        self.task, self.started = index, time.monotonic()
        self.conn.send((index, item))

    def kill(self) -> None:
        with contextlib.suppress(Exception):
            self.process.kill()
        self.process.join(timeout=5)
        with contextlib.suppress(Exception):
            self.conn.close()


def _exit_reason(code: int | None) -> str:
    if code is not None and code < 0:
        try:
            return f"worker died ({signal.Signals(-code).name})"
        except ValueError:
            return f"worker died (signal {-code})"
    return f"worker died (exit code {code})"


def run_supervised(
    fn: Callable[[Any], Any],
    items: Iterable[Any],
    workers: int,
    limits: Limits = NO_LIMITS,
    should_stop: Callable[[], bool] = lambda: False,
    on_kill: Callable[[int, str], None] | None = None,
    initializer: Callable[[], None] | None = None,
) -> Iterator[tuple[int, Any]]:
    """Run ``fn`` on every item in ``workers`` spawned processes; yield ``(index, result)``.

    ``result`` is ``fn(item)`` or a ``TaskFailed``. Results come in completion order. ``fn`` and
    the items must be picklable (a module-level function or a ``functools.partial`` of one).
    ``on_kill(index, reason)`` runs in the parent after a worker was killed or died, before the
    failure is yielded (e.g. to remove what the task left half-written). ``initializer()`` runs
    once in every worker before its first task (picklable too). Returns early, with every worker
    killed, once ``should_stop()`` is true.
    """
    todo = list(enumerate(items))
    todo.reverse()  # pop() from the end gives the items in order
    if not todo:
        return
    ctx = mp.get_context("spawn")
    n_workers = max(1, min(workers, len(todo)))
    pool = [_Worker(ctx, fn, initializer) for _ in range(n_workers)]
    try:
        while todo or any(w.task is not None for w in pool):
            if should_stop():
                return
            for w in pool:
                if w.ready and w.task is None and todo:
                    w.give(*todo.pop())
            watched = [w for w in pool if w.task is not None or not w.ready]
            ready = wait([w.conn for w in watched] + [w.process.sentinel for w in watched], POLL_S)
            if should_stop():
                return
            for i, w in enumerate(pool):
                if w.task is None and w.ready:
                    continue
                reason = None
                if w.conn in ready:
                    try:
                        msg = w.conn.recv()
                    except (EOFError, OSError):
                        reason = _exit_reason(w.process.exitcode)
                    else:
                        if msg == _READY:
                            w.ready = True
                            continue
                        index, result = msg
                        w.task = None
                        yield index, result
                        continue
                elif w.process.sentinel in ready or not w.process.is_alive():
                    w.process.join(timeout=1)
                    reason = _exit_reason(w.process.exitcode)
                elif w.task is not None:
                    reason = _over_limit(w, limits)
                if reason is None:
                    continue
                index = w.task
                w.kill()
                if index is None:  # died before it was ready: a new one would die the same way
                    raise RuntimeError(f"a worker process could not start: {reason}")
                pool[i] = _Worker(ctx, fn, initializer)
                if on_kill is not None:
                    on_kill(index, reason)
                yield index, TaskFailed(reason)
    finally:
        for w in pool:
            w.kill()


def _over_limit(w: _Worker, limits: Limits) -> str | None:
    if limits.time_s is not None and time.monotonic() - w.started > limits.time_s:
        return f"killed: exceeded the time limit of {limits.time_s:g} s per scenario"
    if limits.memory_bytes is not None:
        rss = rss_bytes(w.process.pid)
        if rss is not None and rss > limits.memory_bytes:
            return (
                f"killed: worker memory {format_bytes(rss)} exceeded the cap of "
                f"{format_bytes(limits.memory_bytes)}"
            )
    return None


def run_on_ray(
    fn: Callable[..., Any],
    tasks: list[Any],
    args: tuple[Any, ...],
    *,
    workers: int,
    address: str | None,
    time_s: float | None,
    should_stop: Callable[[], bool],
    unit: str,
) -> Iterator[tuple[Any, Any, str | None]]:
    """``fn(task, *args)`` as Ray tasks, at most ``workers`` at a time: yields ``(task, result,
    None)`` or, for a task that raised or ran past ``time_s`` seconds counted from submission
    (it is cancelled), ``(task, None, reason)`` (``unit`` names a task in the reason). Ray on
    ``address``, else a local instance of ``workers`` CPUs started and shut down here; memory is
    left to Ray's own memory monitor. Returns at once when ``should_stop()`` turns true, cancelling
    what is pending, as ``run_supervised`` does. The one Ray executor of ``build`` and ``drive``."""
    from stylevla.extras import require

    ray = require("ray")  # the [ray] extra
    started_here = not ray.is_initialized()
    if started_here:
        if address:
            ray.init(address=address, log_to_driver=False)
        else:
            ray.init(num_cpus=max(1, workers), include_dashboard=False, log_to_driver=False)
    remote = ray.remote(num_cpus=1, max_retries=0)(fn)
    pending: dict[Any, Any] = {}
    started: dict[Any, float] = {}
    try:
        queue = list(reversed(tasks))
        while queue or pending:
            while queue and len(pending) < max(1, workers):
                task = queue.pop()
                ref = remote.remote(task, *args)
                pending[ref], started[ref] = task, time.monotonic()
            done, _ = ray.wait(list(pending), num_returns=1, timeout=POLL_S)
            if should_stop():
                return
            for ref in done:
                task = pending.pop(ref)
                try:
                    yield task, ray.get(ref), None
                except Exception as exc:
                    yield task, None, f"ray task failed: {exc!r}"[:500]
            if time_s is not None:
                for ref, task in list(pending.items()):
                    if time.monotonic() - started[ref] > time_s:
                        ray.cancel(ref, force=True)
                        pending.pop(ref)
                        yield (
                            task,
                            None,
                            f"killed: exceeded the time limit of {time_s:g} s per {unit}",
                        )
    finally:
        for ref in pending:
            with contextlib.suppress(Exception):
                ray.cancel(ref, force=True)
        if started_here:
            ray.shutdown()
