"""Which torch.jit treatment of the compact answer path is fastest on this CPU.

The runner freezes the traced answer path (``torch.jit.freeze``); this script measures, side by
side and interleaved twice, the eager function, the plain freeze, and the freeze with
``torch.jit.optimize_for_inference`` (oneDNN pre-packing) at batch 1 and 256 on one and two
threads. Random weights of the default size: speed does not depend on them.

    python benchmarks/bench_compact_jit.py [--repeats 300]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
import warnings

import numpy as np
import torch

from stylevla.compact.model import CompactModelConfig, CompactVLA
from stylevla.compact.runner import _Policy
from stylevla.compact.text import TEXT_DIM
from stylevla.train.data import Normalizer


def _inputs(cfg: CompactModelConfig, n: int) -> tuple[torch.Tensor, ...]:
    g = torch.Generator().manual_seed(0)
    size = (n, 3, cfg.image_size, cfg.image_size)
    images = torch.randint(0, 255, size, dtype=torch.uint8, generator=g)
    return (
        images.contiguous(memory_format=torch.channels_last),
        torch.randn(n, TEXT_DIM, generator=g),
        torch.randn(n, cfg.state_dim, generator=g),
        torch.full((n,), 8.0),
        torch.zeros(n),
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=300)
    args = ap.parse_args()
    warnings.simplefilter("ignore")  # torch.jit is deprecated in favour of torch.compile
    cfg = CompactModelConfig()
    model = CompactVLA(cfg).eval().fused_for_inference()
    policy = _Policy(model, Normalizer(np.zeros((6, 5)), np.ones((6, 5)))).eval()
    results: dict[str, dict[str, list[float]]] = {}
    with torch.inference_mode():

        def trace():
            return torch.jit.trace(policy, _inputs(cfg, 1), check_trace=False)

        variants = {
            "eager": policy,
            "freeze": torch.jit.freeze(trace()),
            "freeze+optimize_for_inference": torch.jit.optimize_for_inference(trace()),
        }
        for threads in (1, 2):
            torch.set_num_threads(threads)
            for n in (1, 256):
                x = _inputs(cfg, n)
                reps = args.repeats if n == 1 else max(5, args.repeats // 20)
                row = results.setdefault(f"{threads}_threads_batch{n}_ms", {})
                for _ in range(2):  # interleaved: this VM's speed drifts
                    for name, fn in variants.items():
                        fn(*x)
                        times = []
                        for _ in range(reps):
                            t0 = time.perf_counter()
                            fn(*x)
                            times.append(time.perf_counter() - t0)
                        row.setdefault(name, []).append(round(1000 * statistics.median(times), 3))
    print(json.dumps({"date": time.strftime("%Y-%m-%d"), **results}, indent=2))


if __name__ == "__main__":
    main()
