"""A real two-process CPU DDP run (gloo) launched with ``accelerate launch`` on the tiny model.

``accelerate launch --cpu --num_processes 2`` would start a single process (accelerate's simple
launcher needs mpirun for more), so the run uses ``configs/accelerate/cpu_ddp.yaml``: the
torchrun launcher (``distributed_type: MULTI_GPU``) plus the trainer's CPU/gloo fallback.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

from stylevla.train.trainer import HEAD_NAME, LOG_NAME, RUN_INFO_NAME

ROOT = Path(__file__).resolve().parents[2]
ACCELERATE_CONFIG = ROOT / "configs/accelerate/cpu_ddp.yaml"
TINY_CONFIG = ROOT / "configs/train/tiny_bev.yaml"
STEPS = 3


def accelerate_command() -> list[str]:
    """``accelerate launch`` of this interpreter's environment."""
    script = Path(sys.executable).with_name("accelerate")
    if script.is_file():
        return [str(script), "launch"]
    return [sys.executable, "-m", "accelerate.commands.launch"]


def test_two_process_cpu_ddp_trains(small_bev_export, tmp_path):
    export = small_bev_export
    run_dir = tmp_path / "run"
    cmd = [
        *accelerate_command(),
        "--config_file",
        str(ACCELERATE_CONFIG),
        "-m",
        "stylevla",
        "train",
        "--config",
        str(TINY_CONFIG),
        "model=tiny:qwen2_5_vl",
        f"export_dir={export}",
        f"out_dir={run_dir}",
        f"max_steps={STEPS}",
        "batch_size=1",
        f"save_steps={STEPS}",
    ]
    # one thread per rank: two ranks on a small CPU machine must not oversubscribe it
    env = {**os.environ, "OMP_NUM_THREADS": "1", "TOKENIZERS_PARALLELISM": "false"}
    env.pop("WORLD_SIZE", None)
    env.pop("LOCAL_RANK", None)
    proc = subprocess.run(
        cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300, check=False
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-5000:]
    assert proc.stdout.count("run: ") == 2  # both ranks ran the CLI to the end

    info = json.loads((run_dir / RUN_INFO_NAME).read_text(encoding="utf-8"))
    assert info["world_size"] == 2 and info["num_processes"] == 2
    assert info["distributed_type"] == "MULTI_CPU" and info["backend"] == "gloo"
    assert info["global_step"] == STEPS and math.isfinite(info["train_loss"])

    final = run_dir / "final"
    for name in ("adapter_model.safetensors", "adapter_config.json", HEAD_NAME):
        assert (final / name).is_file(), name
    assert (run_dir / f"checkpoint-{STEPS}" / "adapter_model.safetensors").is_file()

    records = [
        json.loads(line)
        for line in (run_dir / LOG_NAME).read_text(encoding="utf-8").splitlines()
        if line.strip()
    ]
    steps = [r for r in records if "loss_total" in r]
    assert [r["step"] for r in steps] == list(range(1, STEPS + 1))  # main process only
    for rec in steps:
        for key in ("loss", "loss_total", "loss_ce", "loss_reg", "loss_pikc", "w_ce", "w_reg"):
            assert math.isfinite(rec[key]), (key, rec)
        # the terms are summed over the ranks' shares of the step, so they match the
        # Trainer's (all-rank) loss
        assert rec["loss"] == pytest.approx(rec["loss_total"], rel=1e-3)
