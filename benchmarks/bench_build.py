"""Planning instances per second of `stylevla build`: real corpus files or synthetic scenarios,
1 and 2 local workers, and a local two-worker Ray cluster; the shards of every run compared.

Real files (the issue's target): ``--corpus DIR`` builds the fixed 100-file subset listed in
``benchmarks/corpus_subset.txt`` (every traffic source in proportion, see its header) out of
``DIR`` (the unpacked corpus). Synthetic: ``--scenarios N`` writes ``synthetic:N`` once
beforehand. Each run builds into a fresh folder and is timed from the first task to the written
filter. ``--ray`` adds a run on a Ray cluster started here with ``ray start --head --num-cpus 2``
(its own temp dir, stopped afterwards), reached through ``--executor ray --ray-address`` as a
remote cluster would be. Target: >= 150 planning instances/s on a 2-core machine.
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from stylevla.dataset.build import BuildConfig, build_dataset

SUBSET = Path(__file__).with_name("corpus_subset.txt")


def subset_files(corpus: Path, listing: Path = SUBSET) -> list[str]:
    """The files of ``listing`` (one name a line, ``#`` comments) in ``corpus``."""
    names = [
        line.strip()
        for line in listing.read_text().splitlines()
        if line.strip() and not line.startswith("#")
    ]
    missing = [n for n in names if not (corpus / n).is_file()]
    if missing:
        sys.exit(f"{len(missing)} subset files are not in {corpus}, e.g. {missing[0]}")
    return [str(corpus / n) for n in names]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_ray_head(root: Path, cpus: int = 2) -> tuple[subprocess.Popen, str]:
    """A local Ray head node with ``cpus`` worker slots in its own session and temp dir."""
    port = _free_port()
    ray = Path(sys.executable).with_name("ray")
    proc = subprocess.Popen(
        [
            str(ray), "start", "--head", f"--port={port}", f"--num-cpus={cpus}",
            "--node-ip-address=127.0.0.1",
            "--include-dashboard=false", f"--temp-dir={root / 'ray'}", "--block",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )  # fmt: skip
    address = f"127.0.0.1:{port}"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=1):
                return proc, address
        except OSError:
            time.sleep(1)
    stop_ray_head(proc)
    sys.exit("the Ray head did not start within 120 s")


def stop_ray_head(proc: subprocess.Popen) -> None:
    """Stop the head node started here and everything in its session (its workers)."""
    for sig in (signal.SIGTERM, signal.SIGKILL):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            return
        try:
            proc.wait(timeout=30)
            time.sleep(2)
        except subprocess.TimeoutExpired:
            continue


def shard_bytes(out: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted((out / "instances").glob("*.parquet"))}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--corpus", type=Path, help="the unpacked real corpus (100-file subset)")
    parser.add_argument("--subset", type=Path, default=SUBSET)
    parser.add_argument("--scenarios", type=int, default=20, help="synthetic:N without --corpus")
    parser.add_argument("--samples", type=int, default=400)
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--ray", action="store_true", help="also a local 2-worker Ray cluster")
    parser.add_argument("--no-occlusion", action="store_true")
    args = parser.parse_args()

    root = Path(tempfile.mkdtemp(prefix="stylevla-bench-"))
    if args.corpus:
        files = subset_files(args.corpus, args.subset)
        what = f"{len(files)} real corpus files ({args.subset.name})"
    else:
        from stylevla.scenarios.synth import write_synthetic

        files = [str(p) for p in write_synthetic(args.scenarios, 0, root / "xml")]
        what = f"{len(files)} synthetic scenarios"
    config = BuildConfig(samples=args.samples, occlusion=not args.no_occlusion)
    print(f"{what}, {args.samples} samples, occlusion={config.occlusion}")
    print(
        f"{'run':>14} {'instances':>10} {'seconds':>8} {'inst/s':>8} {'speed-up':>9} {'same shards':>12}"
    )
    runs = [("local", w) for w in args.workers] + ([("ray", 2)] if args.ray else [])
    base_rate, base_shards = None, None
    try:
        for executor, workers in runs:
            out = root / f"{executor}{workers}"
            head, address = (None, None)
            if executor == "ray":
                head, address = start_ray_head(root, workers)
            try:
                t0 = time.perf_counter()
                summary = build_dataset(
                    files, out, config, workers=workers, executor=executor, ray_address=address
                )
                dt = time.perf_counter() - t0
            finally:
                if head is not None:
                    stop_ray_head(head)
            rate = summary.instances / dt
            shards = shard_bytes(out)
            base_rate = base_rate or rate
            base_shards = base_shards or shards
            same = "yes" if shards == base_shards else "NO"
            label = f"{executor} x{workers}"
            print(
                f"{label:>14} {summary.instances:>10} {dt:>8.1f} {rate:>8.1f} "
                f"{rate / base_rate:>9.2f} {same:>12}",
                flush=True,
            )
    finally:
        shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    main()
