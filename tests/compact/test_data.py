"""The compact model's split cache: runs side by side may share one cache folder."""

from __future__ import annotations

import multiprocessing as mp

import numpy as np

from stylevla.compact.data import _read_cache, _write_cache, load_split


def _write_many(split, path, n: int, barrier) -> None:
    barrier.wait()
    for _ in range(n):
        _write_cache(split, path)


def test_two_writers_of_one_cache_file_both_finish(compact_export, tmp_path):
    split = load_split(compact_export, "train", 32)
    path = tmp_path / "cache" / "train.npz"
    ctx = mp.get_context("fork")
    barrier = ctx.Barrier(2)
    procs = [ctx.Process(target=_write_many, args=(split, path, 30, barrier)) for _ in range(2)]
    for p in procs:
        p.start()
    for p in procs:
        p.join(120)
    assert [p.exitcode for p in procs] == [0, 0]  # a shared temp name made one fail
    assert sorted(f.name for f in path.parent.iterdir()) == ["train.npz"]
    again = _read_cache(path)
    assert again.ids == split.ids and np.array_equal(again.style_targets, split.style_targets, True)
