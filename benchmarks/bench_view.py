"""How fast `stylevla view` opens a large dataset: 100k instances in 1,000 Parquet shards.

A DATA_DIR is generated with `DatasetStore.write_table` (the build's writer): one template
shard of 100 planning instances with every column filled at the real shapes (6 history rows,
10 agents, a 6-state future and five style futures, a goal polygon), copied into 1,000 shards
of 100 rows with their own scenario and instance ids. Then, side by side in one process:

- the viewer's open: `open_folders` + the first scenario list (the index columns of every
  shard), a second scenario list (nothing changed: the cached index), one scenario's step list,
  one sample's full row (one shard read, filtered on the id);
- the baseline it avoids: reading every column of every shard (`DatasetStore.read_instances`);
- `stylevla view DATA_DIR` as a user starts it (a fresh interpreter: imports, open, server):
  seconds until `/api/scenarios` answers.

The page's own time to first paint is not included (the browser is not part of this).
"""

from __future__ import annotations

import argparse
import json
import math
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

import numpy as np
import pyarrow as pa

from stylevla.dataset.instance import INSTANCE_SCHEMA, make_instance_id
from stylevla.dataset.store import DatasetStore
from stylevla.styles import STYLES


def _template_rows(n: int, rng: np.random.Generator) -> list[dict]:
    rows = []
    for i in range(n):
        style = STYLES[i % len(STYLES)]
        t = np.arange(1, 7) * 0.5
        v = 8.0 + rng.random()
        fut = np.stack([t, v * t, 0.1 * t, np.full(6, v), np.zeros(6), np.zeros(6)], 1)
        th = np.arange(-5, 1) * 0.1
        hist = np.stack([th, v * th, 0 * th, np.full(6, v), 0 * th, 0 * th], 1)
        agents = [
            {
                "id": k,
                "type": "car",
                "x": float(5 * k),
                "y": 3.5,
                "v": 5.0,
                "heading": 0.0,
                "length": 4.5,
                "width": 1.8,
            }
            for k in range(10)
        ]
        rows.append(
            {
                "instance_id": make_instance_id("ZAM_Bench-1_1_T-1", 1, style, i // 5),
                "scenario_id": "ZAM_Bench-1_1_T-1",
                "planning_problem_id": 1,
                "style": style,
                "step": i // 5,
                "time_s": 0.5 * (i // 5),
                "source": "synthetic",
                "source_sha256": "0" * 64,
                "horizon_s": 3.0,
                "ego_history": hist.tolist(),
                "agents": agents,
                "goal": {
                    "kind": "shape",
                    "x": 50.0,
                    "y": 0.0,
                    "polygon": [[45.0, -2.0], [55.0, -2.0], [55.0, 2.0], [45.0, 2.0]],
                    "time_min_s": None,
                    "time_max_s": None,
                    "v_min": None,
                    "v_max": None,
                },
                "future": fut.tolist(),
                "style_futures": {s: (fut + 0.01 * j).tolist() for j, s in enumerate(STYLES)},
                "style_gap": {s: 0.1 * j for j, s in enumerate(STYLES)},
                "frame": {"x0": 0.0, "y0": 0.0, "theta0": 0.0},
                "features": [v, 0.1, 0.2, 0.3, 0.4, 0.5],
                "conformance": 90.0,
                "kept": True,
                "bev_path": "",
                "fpv_path": "",
            }
        )
    return rows


def make_dataset(root: Path, shards: int, per_shard: int) -> Path:
    """A DATA_DIR of ``shards`` × ``per_shard`` instances (module docstring)."""
    store = DatasetStore(root)
    template = pa.Table.from_pylist(
        _template_rows(per_shard, np.random.default_rng(0)), schema=INSTANCE_SCHEMA
    )
    scenarios = {}
    for k in range(shards):
        sid = f"ZAM_Bench-{k}_1_T-1"
        ids = [
            make_instance_id(sid, 1, r["style"], r["step"])
            for r in template.select(["style", "step"]).to_pylist()
        ]
        table = template.set_column(0, "instance_id", pa.array(ids, pa.string()))
        table = table.set_column(1, "scenario_id", pa.array([sid] * per_shard, pa.string()))
        key = f"{sid}-{k:010x}"
        store.write_table(key, table)
        scenarios[key] = {"status": "done", "file": f"{sid}.xml", "n_instances": per_shard,
                          "episodes": [], "reason": ""}  # fmt: skip
    (root / "manifest.json").write_text(json.dumps({"config": {}, "scenarios": scenarios}))
    return root


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def cli_start(data_dir: Path) -> float:
    """Seconds from starting `stylevla view DATA_DIR` to the first answered scenario list."""
    port = _free_port()
    t0 = time.perf_counter()
    proc = subprocess.Popen(
        [sys.executable, "-m", "stylevla", "view", str(data_dir), "--port", str(port)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        while True:
            try:
                with urllib.request.urlopen(
                    f"http://127.0.0.1:{port}/api/scenarios", timeout=60
                ) as r:
                    n = len(json.load(r)["scenarios"])
                break
            except OSError:
                if proc.poll() is not None:
                    raise RuntimeError("stylevla view exited") from None
                time.sleep(0.05)
        elapsed = time.perf_counter() - t0
        assert n > 0
        return elapsed
    finally:
        proc.terminate()
        proc.wait(timeout=30)


def main() -> None:
    from stylevla.view.catalog import open_folders

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--shards", type=int, default=1000)
    parser.add_argument("--per-shard", type=int, default=100)
    parser.add_argument("--out", type=Path, default=None, help="keep the DATA_DIR here")
    args = parser.parse_args()

    tmp = None
    if args.out is None:
        tmp = tempfile.TemporaryDirectory(prefix="bench_view_")
        root = Path(tmp.name) / "data"
    else:
        root = args.out
    t0 = time.perf_counter()
    make_dataset(root, args.shards, args.per_shard)
    n = args.shards * args.per_shard
    size = sum(p.stat().st_size for p in (root / "instances").glob("*.parquet"))
    print(f"generated {n:,} instances in {args.shards:,} shards ({size / 2**20:.0f} MiB) "
          f"in {time.perf_counter() - t0:.1f} s")  # fmt: skip

    t0 = time.perf_counter()
    catalog = open_folders([root])
    listing = catalog.scenarios()
    t_open = time.perf_counter() - t0
    t0 = time.perf_counter()
    catalog.scenarios()
    t_again = time.perf_counter() - t0
    sid = listing["scenarios"][len(listing["scenarios"]) // 2]["id"]
    t0 = time.perf_counter()
    scenario = catalog.scenario(sid)
    t_scenario = time.perf_counter() - t0
    iid = scenario["rollouts"][0]["steps"][3]["id"]
    t0 = time.perf_counter()
    sample = catalog.sample(iid)
    t_sample = time.perf_counter() - t0
    assert len(listing["scenarios"]) == args.shards and len(sample["futures"]) == len(STYLES)

    t0 = time.perf_counter()
    full = DatasetStore(root).read_instances()
    t_full = time.perf_counter() - t0
    assert full.num_rows == n
    del full
    t_cli = cli_start(root)

    def ms(s: float) -> str:
        return f"{1000 * s:.0f} ms" if s < 10 else f"{s:.1f} s"

    print(f"open + first scenario list: {ms(t_open)} ({len(listing['scenarios']):,} scenarios)")
    print(f"scenario list again (cached index): {ms(t_again)}")
    print(f"one scenario's steps: {ms(t_scenario)}; one sample's full row: {ms(t_sample)}")
    print(f"baseline, every column of every shard (read_instances): {ms(t_full)} "
          f"({t_full / t_open:.1f}× the viewer's open)")  # fmt: skip
    print(f"`stylevla view DATA_DIR` until /api/scenarios answers (fresh process): {ms(t_cli)}")
    if tmp is not None:
        tmp.cleanup()
    assert math.isfinite(t_open)


if __name__ == "__main__":
    main()
