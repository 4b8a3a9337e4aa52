"""Supervised worker processes: time limit, memory cap, dead workers, stopping (real processes)."""

from __future__ import annotations

import os
import time
from pathlib import Path

from stylevla.dataset.pool import NO_LIMITS, Limits, TaskFailed, rss_bytes, run_supervised


def _task(item: tuple[str, float | str]) -> str:
    """What a test task does, by name: sleep, hold memory, die, raise, or answer at once."""
    kind, value = item
    if kind == "sleep":
        time.sleep(value)
    elif kind == "hang":  # note the pid in folder ``value``, then hang
        Path(value, str(os.getpid())).touch()
        time.sleep(60)
    elif kind == "memory":
        block = bytearray(int(value))  # zero pages are not resident until touched
        for i in range(0, len(block), 4096):
            block[i] = 1
        time.sleep(30)
    elif kind == "die":
        os._exit(int(value))
    elif kind == "raise":
        raise ValueError("bad item")
    return f"{kind} {value} in {os.getpid()}"


def _results(items, workers=2, limits=NO_LIMITS, **kwargs) -> dict[int, object]:
    return dict(run_supervised(_task, items, workers, limits, **kwargs))


def test_a_task_over_the_time_limit_is_killed_and_the_others_finish():
    t0 = time.monotonic()
    out = _results([("sleep", 60.0), ("ok", 1), ("ok", 2), ("ok", 3)], limits=Limits(time_s=1.0))
    assert time.monotonic() - t0 < 30
    assert isinstance(out[0], TaskFailed) and "time limit of 1 s" in out[0].reason
    assert [out[i].split()[:2] for i in (1, 2, 3)] == [["ok", "1"], ["ok", "2"], ["ok", "3"]]


def test_a_worker_over_the_memory_cap_is_killed_with_the_reason():
    baseline = rss_bytes(os.getpid())
    assert baseline is not None
    cap = 200 * 2**20
    out = _results([("memory", 400 * 2**20), ("ok", 1)], limits=Limits(memory_bytes=cap))
    assert isinstance(out[0], TaskFailed)
    assert (
        "exceeded the cap of 200 MiB" in out[0].reason and "killed: worker memory" in out[0].reason
    )
    assert out[1].startswith("ok 1")


def test_a_dying_worker_or_a_raising_task_is_reported_and_replaced():
    out = _results([("die", 3), ("raise", 0), ("ok", 1), ("ok", 2)], workers=1)
    assert out[0] == TaskFailed("worker died (exit code 3)")
    assert out[1].reason == "unexpected ValueError: bad item"
    assert "Traceback" in out[1].traceback and "_task" in out[1].traceback  # kept for the log
    assert out[2].startswith("ok 1") and out[3].startswith("ok 2")


def test_should_stop_kills_every_worker_and_yields_nothing_more(tmp_path):
    start = time.monotonic()
    hang = ("hang", str(tmp_path))
    gen = run_supervised(
        _task,
        [("ok", 0), hang, hang, ("ok", 1)],
        2,
        should_stop=lambda: len(list(tmp_path.iterdir())) == 2,
    )
    got = list(gen)
    assert time.monotonic() - start < 30
    assert [i for i, _ in got] == [0]  # the hanging ones were stopped, the last never ran
    pids = [int(p.name) for p in tmp_path.iterdir()]
    assert len(pids) == 2
    time.sleep(0.5)
    assert all(_gone(pid) for pid in pids)


def _gone(pid: int) -> bool:
    """Whether process ``pid`` no longer runs (absent or a zombie)."""
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().split(") ")[1].startswith("Z")
    except OSError:
        return True
