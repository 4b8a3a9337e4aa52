"""Compact VLA inference speed: batch 1 on one CPU core and batched throughput, side by side
with the CTRA physics baseline answering the same prompts.

Targets (issue: compact VLA): ≤ 5 ms per trajectory at batch 1 on one core, ≥ 1,000
trajectories/s batched. Measured four ways: the network alone (prepared tensors) run eagerly and
as the runner runs it (traced and frozen), end to end
from prompt text + decoded frame to the answer JSON texts (parse, embed — cached command —,
forward, format), and the CTRA baseline's prompt → answer for scale. Also one training step
(batch 128) with the frames NCHW vs channels-last, side by side. Speed does not depend on the
weights: without ``--run`` a randomly initialised model of the default size is used.

    python benchmarks/bench_compact.py [--export data/demo/export_bev] [--run RUN_DIR]
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import time
from pathlib import Path

import numpy as np
import torch


def _median_ms(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1000.0 * statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--export", type=Path, default=Path("data/demo/export_bev"))
    ap.add_argument("--run", type=Path, default=None, help="trained compact RUN_DIR")
    ap.add_argument("--repeats", type=int, default=200)
    ap.add_argument("--batch", type=int, default=256)
    args = ap.parse_args()

    from stylevla.compact.data import encode_inputs, load_image
    from stylevla.compact.model import CompactModelConfig, CompactVLA
    from stylevla.compact.runner import CompactRunner
    from stylevla.compact.text import CommandEncoder
    from stylevla.compact.train import CompactConfig, predict_physical, save_model
    from stylevla.eval.runners.baselines import PhysicsBaseline
    from stylevla.eval.samples import load_samples
    from stylevla.train.data import Normalizer

    samples = load_samples(args.export, "test") or load_samples(args.export, "train")
    if args.run is None:  # random weights: speed does not depend on them
        import tempfile

        cfg = CompactModelConfig()
        model = CompactVLA(cfg).eval()
        norm = Normalizer(np.zeros((6, 5)), np.ones((6, 5)))
        encoder = CommandEncoder()
        encoder.warm(encode_inputs([s.prompt for s in samples], []).commands)
        run = Path(tempfile.mkdtemp()) / "random"
        save_model(run, model, norm, encoder, CompactConfig(export_dir=str(args.export)))
    else:
        run = args.run
    runner = CompactRunner(run)
    mcfg = runner.model.config
    size = mcfg.image_size
    prompts = [s.prompt for s in samples]
    frames = [load_image(s.image_path, size, mcfg.image_crop) for s in samples]
    runner.predict_arrays(prompts[:1], frames[:1])  # warm-up (and any unseen command)
    runner.encoder.warm(encode_inputs(prompts, []).commands)

    reps = (args.batch + len(prompts) - 1) // len(prompts)
    big_prompts = (prompts * reps)[: args.batch]
    big_frames = (frames * reps)[: args.batch]
    inputs = encode_inputs(big_prompts, big_frames)
    img = torch.from_numpy(inputs.images).contiguous(memory_format=torch.channels_last)
    txt = torch.from_numpy(runner.encoder.encode(inputs.commands))
    st = torch.from_numpy(inputs.states)
    sp = torch.from_numpy(inputs.speeds)
    yr = torch.from_numpy(inputs.yaw_rates)

    def eager(n: int):
        with torch.inference_mode():
            predict_physical(
                runner.model, runner.normalizer, img[:n], txt[:n], st[:n], sp[:n], yr[:n]
            )

    def net(n: int):  # what the runner calls: the traced and frozen answer path
        with torch.inference_mode():
            runner._policy(img[:n], txt[:n], st[:n], sp[:n], yr[:n])

    def train_steps(layout, threads: int) -> float:
        """Median ms of one training step (forward, backward, AdamW) on batch 128 real frames."""
        import stylevla.compact.model as model_module

        torch.set_num_threads(threads)
        model_module.FRAME_MEMORY_FORMAT = layout
        torch.manual_seed(0)
        net = CompactVLA(mcfg).train()
        opt = torch.optim.AdamW(net.parameters(), 1e-3)
        b = slice(0, 128)
        target = torch.randn(len(img[b]), mcfg.horizon_steps, 5)

        def step():
            pred, gate = net.outputs(img[b].contiguous(), txt[b], st[b])
            loss = ((pred - target) ** 2).mean() + gate.float().mean()
            opt.zero_grad()
            loss.backward()
            opt.step()

        step()
        ms = _median_ms(step, 9)
        model_module.FRAME_MEMORY_FORMAT = torch.channels_last
        return ms

    training = {}
    for threads in (1, torch.get_num_threads()):
        for _ in range(2):  # interleaved, twice: this VM's speed drifts
            for name, layout in (
                ("nchw", torch.contiguous_format),
                ("channels_last", torch.channels_last),
            ):
                training.setdefault(f"{threads}_threads_{name}_ms", []).append(
                    round(train_steps(layout, threads), 1)
                )

    ctra = PhysicsBaseline("ctra")
    results = {"threads": {}}
    for threads in (1, torch.get_num_threads()):
        torch.set_num_threads(threads)
        k = iter(range(10**9))
        one_eager = _median_ms(lambda: eager(1), args.repeats)
        one_net = _median_ms(lambda: net(1), args.repeats)
        one_e2e = _median_ms(
            lambda: runner.answer_arrays([prompts[next(k) % len(prompts)]], [frames[0]]),  # noqa: B023
            args.repeats,
        )
        batch_eager = _median_ms(lambda: eager(args.batch), max(5, args.repeats // 20))
        batch_net = _median_ms(lambda: net(args.batch), max(5, args.repeats // 20))
        batch_e2e = _median_ms(
            lambda: runner.answer_arrays(big_prompts, big_frames), max(5, args.repeats // 20)
        )
        results["threads"][threads] = {
            "batch1_network_eager_ms": round(one_eager, 3),
            "batch1_network_ms": round(one_net, 3),
            "batch1_end_to_end_ms": round(one_e2e, 3),
            f"batch{args.batch}_network_eager_traj_per_s": round(
                1000.0 * args.batch / batch_eager, 1
            ),
            f"batch{args.batch}_network_traj_per_s": round(1000.0 * args.batch / batch_net, 1),
            f"batch{args.batch}_end_to_end_traj_per_s": round(1000.0 * args.batch / batch_e2e, 1),
        }
    j = iter(range(10**9))
    ctra_ms = _median_ms(lambda: ctra.answer(prompts[next(j) % len(prompts)]), args.repeats)
    one = results["threads"][1]
    results.update(
        {
            "date": time.strftime("%Y-%m-%d"),
            "machine": f"{platform.processor() or platform.machine()}, {torch.get_num_threads()} threads max",
            "model": str(args.run or "random weights, default size"),
            "parameters": runner.settings["parameters"],
            "image_size": size,
            "training_step_batch128_ms": training,
            "ctra_baseline_ms_per_prompt": round(ctra_ms, 3),
            "ratio_compact_e2e_vs_ctra_batch1": round(one["batch1_end_to_end_ms"] / ctra_ms, 2),
            "target_batch1_ms": 5.0,
            "target_batched_traj_per_s": 1000.0,
            "batch1_target_met": one["batch1_end_to_end_ms"] <= 5.0,
            "batched_target_met": max(
                r[f"batch{args.batch}_end_to_end_traj_per_s"] for r in results["threads"].values()
            )
            >= 1000.0,
        }
    )
    print(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
