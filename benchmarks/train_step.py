"""Training-step time of the tiny Qwen2.5-VL on CPU with the full hybrid loss (CE + REG + PIKC).

Builds a small BEV export from the bundled scenarios (build, render BEV, export --all), then trains
`configs/train/tiny_bev.yaml` for a number of steps and reports the seconds per optimiser step the
trainer recorded (`run_info.json`) and wall time. The GPU benchmark (`gpu_qlora.py`, Qwen3-VL-4B at
its real size) needs a CUDA machine and has not been run.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

from stylevla.dataset.build import BuildConfig, build_dataset
from stylevla.experiments.runs import main_train
from stylevla.export.llava import export_dataset
from stylevla.render.run import RenderConfig, render_dataset


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=40)
    parser.add_argument("--batch-size", type=int, default=2)
    args = parser.parse_args()

    root = Path(tempfile.mkdtemp(prefix="stylevla-train-bench-"))
    build_dataset(["bundled"], root / "data", BuildConfig(samples=100), workers=0)
    render_dataset(root / "data", RenderConfig(views=("bev",)), workers=0)
    export_dataset(root / "data", root / "export", view="bev", include_all=True)
    t0 = time.perf_counter()
    run = main_train(
        "configs/train/tiny_bev.yaml",
        [
            f"export_dir={root / 'export'}",
            f"out_dir={root / 'run'}",
            f"max_steps={args.steps}",
            f"batch_size={args.batch_size}",
            f"save_steps={args.steps}",
        ],
    )
    wall = time.perf_counter() - t0
    info = json.loads((Path(run) / "run_info.json").read_text())
    print(f"tiny Qwen2.5-VL, batch {args.batch_size}, {args.steps} steps, CPU")
    print(
        f"run_info: {json.dumps({k: v for k, v in info.items() if 'second' in k or 'step' in k})}"
    )
    print(
        f"wall time incl. model build and data loading: {wall:.1f} s ({wall / args.steps:.3f} s/step)"
    )


if __name__ == "__main__":
    main()
