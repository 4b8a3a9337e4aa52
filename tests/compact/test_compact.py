"""The compact VLA end to end on a small real export: training, checkpoints and resume,
reloading, the harness in-process and over HTTP, unseen commands, and the ablation runner."""

from __future__ import annotations

import dataclasses
import json
import math
import shutil

import numpy as np
import pytest
import torch

from stylevla.compact.data import encode_inputs, load_image, load_split
from stylevla.compact.prompt_inputs import (
    BASE_STATE_DIM,
    LEAD_FEATURES,
    LEAD_STATE_DIM,
    ROUTE_FEATURES,
)
from stylevla.compact.runner import CompactRunner
from stylevla.compact.text import TEXT_DIM
from stylevla.compact.train import epoch_pool, load_compact_config, load_model, save_model
from stylevla.eval.evaluate import evaluate_run
from stylevla.eval.parse import parse_answer
from stylevla.eval.run import load_predictions, run_predictions
from stylevla.eval.runners import make_runner
from stylevla.eval.samples import load_samples
from stylevla.experiments.runs import main_train
from stylevla.export.llava import export_dataset
from stylevla.train.figures import read_log

from ..dataset.conftest import build_route_data
from ..export.conftest import build_export_data
from ..serving import LocalServer
from .conftest import compact_overrides

CONFIG = "configs/train/compact_bev.yaml"


def test_training_lowers_the_loss_and_writes_the_run(compact_run):
    log = read_log(compact_run / "train_log.jsonl")
    reg = [r["loss_reg_total"] for r in log]
    assert np.mean(reg[-2:]) < 0.7 * np.mean(reg[:2])
    assert all("w_reg" in r and "loss_ce" not in r for r in log)
    assert any("val_ade" in r for r in log)
    gate = [r["loss_gate"] for r in log]  # the cruise gate (on in the shipped config) learns too
    assert np.mean(gate[-2:]) < np.mean(gate[:2])
    assert all(0.0 <= r["val_cruise_acc"] <= 1.0 for r in log if "val_ade" in r)
    for name in ("model.pt", "model_config.json", "normalizer.json", "embeddings.json"):
        assert (compact_run / "final" / name).is_file()
    assert (compact_run / "train_dynamics.png").stat().st_size > 0
    meta = json.loads((compact_run / "run_meta.json").read_text())
    assert meta["steps"] == 40 and not meta["stopped_early"]
    assert not (compact_run / "cache").exists()  # the decoded frames go with a finished run


def test_keep_cache_keeps_the_decoded_frames_for_a_rerun(compact_export, tmp_path):
    out = main_train(
        CONFIG, compact_overrides(compact_export, tmp_path / "kept", keep_cache="true", max_steps=2)
    )
    assert list((out / "cache").glob("*.npz"))


def test_saved_model_reloads_and_predicts_the_same(compact_run, compact_export, tmp_path):
    samples = load_samples(compact_export, "test")
    first = CompactRunner(compact_run)
    answers = [first.predict(s) for s in samples]
    model, norm, encoder = load_model(compact_run)
    cfg = load_compact_config(None, [f"export_dir={compact_export}"])
    save_model(tmp_path / "copy", model, norm, encoder, cfg)
    again = CompactRunner(tmp_path / "copy")
    assert [again.predict(s) for s in samples] == answers
    last = sorted((compact_run / "checkpoints").glob("checkpoint-*"))[-1]
    assert [CompactRunner(last).predict(s) for s in samples] == answers
    for a in answers:
        parsed = parse_answer(a, 3.0)
        assert parsed.ok and parsed.states.shape == (6, 5)


def test_the_kinematic_decoder_trains_and_answers_consistent_trajectories(compact_export, tmp_path):
    run = main_train(
        CONFIG, compact_overrides(compact_export, tmp_path / "kin", decoder="kinematic")
    )
    reg = [r["loss_reg_total"] for r in read_log(run / "train_log.jsonl")]
    assert np.mean(reg[-2:]) < 0.7 * np.mean(reg[:2])
    runner = CompactRunner(run)
    assert runner.model.config.decoder == "kinematic"
    for sample in load_samples(compact_export, "test"):
        parsed = parse_answer(runner.predict(sample), 3.0)
        assert parsed.ok and np.isfinite(parsed.states).all()
        assert np.all(parsed.states[:, 2] >= 0)  # integrated speeds: it never reverses


def test_resume_continues_the_same_loss_curve(compact_export, tmp_path):
    full = tmp_path / "full"
    opts = dict(max_steps=10, save_steps=5, logging_steps=1, save_total_limit=3, mirror_prob=0.5)
    main_train(CONFIG, compact_overrides(compact_export, full, **opts))
    cut = tmp_path / "cut"
    shutil.copytree(full, cut)
    shutil.rmtree(cut / "final")
    shutil.rmtree(cut / "checkpoints" / "checkpoint-10")
    main_train(
        CONFIG,
        compact_overrides(compact_export, cut, resume_from_checkpoint="last", **opts),
    )
    a, b = read_log(full / "train_log.jsonl"), read_log(cut / "train_log.jsonl")
    assert [r["step"] for r in b] == [r["step"] for r in a] == list(range(1, 11))
    for ra, rb in zip(a, b, strict=True):
        assert rb["loss_total"] == pytest.approx(ra["loss_total"], rel=1e-5, abs=1e-7)
    # weights agree up to the CPU kernels' non-associative float sums (not bit for bit)
    ma, _, _ = load_model(full)
    mb, _, _ = load_model(cut)
    for pa, pb in zip(ma.state_dict().values(), mb.state_dict().values(), strict=True):
        torch.testing.assert_close(pa.float(), pb.float(), rtol=0, atol=2e-3)


def test_the_fpv_config_trains_on_fpv_frames_and_answers_valid_trajectories(
    compact_fpv_export, tmp_path
):
    out = main_train(
        "configs/train/compact_fpv.yaml",
        compact_overrides(compact_fpv_export, tmp_path / "fpv", max_steps=10, save_steps=10),
    )
    cfg = json.loads((out / "final" / "compact_config.json").read_text())
    assert cfg["view"] == "fpv" and cfg["export_dir"] == str(compact_fpv_export)
    logged = [r for r in read_log(out / "train_log.jsonl") if "val_ade" in r]
    assert logged and not any("val_overlap" in r for r in logged)  # no agent table to read
    samples = load_samples(compact_fpv_export, "test")
    assert samples and all("fpv" in str(s.image_path) for s in samples)
    runner = CompactRunner(out)
    for s in samples:
        parsed = parse_answer(runner.predict(s), 3.0)
        assert parsed.ok and parsed.states.shape == (6, 5) and np.isfinite(parsed.states).all()


def test_route_features_train_a_model_that_reads_the_route_section(tmp_path):
    """A real build of two corpus files, exported with the route section: the model trained
    with ``route_features`` reads the section's numbers (its answer moves with them), and a plain
    export is refused by name before anything is trained."""
    from stylevla.export.prompts import ROUTE_TEMPLATE, with_command

    data_dir, _ = build_route_data(tmp_path)
    export = tmp_path / "export"
    export_dataset(
        data_dir, export, include_all=True, template=ROUTE_TEMPLATE, ratios=(0.6, 0.2, 0.2)
    )
    out = main_train(
        CONFIG,
        compact_overrides(export, tmp_path / "route", route_features="true", max_steps=10),
    )
    saved = json.loads((out / "final" / "model_config.json").read_text())
    assert saved["route_features"] is True
    runner = CompactRunner(out)
    assert runner.model.state_mean.shape == (BASE_STATE_DIM + ROUTE_FEATURES,)
    sample = load_samples(export, "train")[0]
    assert parse_answer(runner.predict(sample), 3.0).ok
    speed = sample.prompt.split("Target speed ")[1].split(" m/s")[0]
    slower = with_command(sample.prompt, f"Target speed {speed} m/s", "Target speed 1.00 m/s")
    frame = load_image(sample.image_path, 32, None)
    batch = encode_inputs([sample.prompt, slower], [frame, frame], runner.template)
    assert batch.states[:, LEAD_STATE_DIM + 1].tolist() == [float(speed), 1.0]
    with torch.no_grad():
        out = runner.model.eval()(
            torch.from_numpy(batch.images), torch.zeros(2, TEXT_DIM), torch.from_numpy(batch.states)
        )
    assert not torch.allclose(out[0], out[1])  # the target speed moves the answer
    # a prompt without the section is refused by name, not answered from a zero block
    plain_prompt = (
        sample.prompt.split("\n\nRoute Ahead:")[0]
        + "\n\nStyle Command:"
        + (sample.prompt.split("\n\nStyle Command:")[1])
    )
    with pytest.raises(ValueError, match="Route Ahead"):
        runner.predict(dataclasses.replace(sample, prompt=plain_prompt))
    plain = tmp_path / "plain"
    export_dataset(data_dir, plain, include_all=True, ratios=(0.6, 0.2, 0.2))
    with pytest.raises(ValueError, match="--route"):
        main_train(CONFIG, compact_overrides(plain, tmp_path / "no", route_features="true"))


def test_lead_features_train_a_model_that_reads_the_lead_block(compact_export, tmp_path):
    out = main_train(
        CONFIG,
        compact_overrides(
            compact_export, tmp_path / "lead", lead_features="true", max_steps=10, save_steps=10
        ),
    )
    saved = json.loads((out / "final" / "model_config.json").read_text())
    assert saved["state_dim"] == LEAD_STATE_DIM
    runner = CompactRunner(out)
    assert runner.model.state_std[BASE_STATE_DIM:].shape == (LEAD_FEATURES,)
    for s in load_samples(compact_export, "test"):
        parsed = parse_answer(runner.predict(s), 3.0)
        assert parsed.ok and np.isfinite(parsed.states).all()


def test_a_multi_modal_run_trains_its_mode_head_and_answers_one_mode(compact_export, tmp_path):
    out = main_train(
        CONFIG,
        compact_overrides(compact_export, tmp_path / "modes", modes=3, max_steps=10, save_steps=10),
    )
    assert json.loads((out / "final" / "model_config.json").read_text())["modes"] == 3
    logged = [r for r in read_log(out / "train_log.jsonl") if "loss_mode" in r]
    assert logged and all(np.isfinite(r["loss_mode"]) for r in logged)
    runner = CompactRunner(out)
    for s in load_samples(compact_export, "test"):
        parsed = parse_answer(runner.predict(s), 3.0)
        assert parsed.ok and parsed.states.shape == (6, 5) and np.isfinite(parsed.states).all()
    with pytest.raises(ValueError, match="modes"):
        main_train(CONFIG, compact_overrides(compact_export, tmp_path / "bad", modes=2,
                                              style_heads="true"))  # fmt: skip
    assert not (tmp_path / "bad" / "final").exists()


def test_brake_repeat_draws_the_hard_braking_answers_more_often():
    target = torch.zeros(5, 6, 5)
    target[1, 3, 3] = -2.5  # brakes at 2.5 m/s² at one step
    target[3, :, 3] = -1.5  # brakes, but gently
    assert epoch_pool(target, 1, 2.0).tolist() == [0, 1, 2, 3, 4]
    assert sorted(epoch_pool(target, 3, 2.0).tolist()) == [0, 1, 1, 1, 2, 3, 4]
    assert sorted(epoch_pool(target, 2, 1.0).tolist()) == [0, 1, 1, 2, 3, 3, 4]


def test_a_brake_repeat_run_draws_the_braking_samples_more_often(tmp_path):
    data = build_export_data(tmp_path / "data", n_scenarios=4, accel_offset=2.1)
    export = tmp_path / "export"
    export_dataset(data.data_dir, export, view="bev", horizon=3.0, ratios=(0.6, 0.2, 0.2))
    targets = torch.as_tensor(load_split(export, "train", 32).targets)
    hard = int((targets[:, :, 3].amin(dim=1) < -2.0).sum())
    assert 0 < hard < len(targets)  # Sporty and Safety brake harder than 2 m/s²
    runs = {
        repeat: main_train(
            CONFIG,
            compact_overrides(
                export, tmp_path / f"r{repeat}", brake_repeat=repeat, epochs=1, max_steps=-1
            ),
        )
        for repeat in (1, 4)
    }
    steps = {r: read_log(out / "train_log.jsonl")[-1]["step"] for r, out in runs.items()}
    assert steps == {1: math.ceil(len(targets) / 8), 4: math.ceil((len(targets) + 3 * hard) / 8)}
    meta = json.loads((runs[4] / "run_meta.json").read_text())
    assert (meta["train_samples"], meta["epoch_draws"]) == (len(targets), len(targets) + 3 * hard)
    with pytest.raises(ValueError, match="brake_repeat"):
        main_train(CONFIG, compact_overrides(export, tmp_path / "bad", brake_repeat=0))


def test_unknown_style_word_still_gives_a_valid_trajectory(compact_run, compact_export):
    runner = CompactRunner(compact_run)
    sample = load_samples(compact_export, "test")[0]
    head, _, tail = sample.prompt.partition("Style Command:\n")
    rest = tail.split("\n", 1)[1]
    prompt = f"{head}Style Command:\nDrive like a zorblax on a quiet Sunday.\n{rest}"
    assert not runner.encoder.known("Drive like a zorblax on a quiet Sunday.")
    from stylevla.eval.runners.base import sample_messages

    messages = sample_messages(sample)
    messages[-1]["content"][1]["text"] = prompt
    parsed = parse_answer(runner.predict_messages(messages), 3.0)
    assert parsed.ok and np.isfinite(parsed.states).all()
    assert runner.encoder.known("Drive like a zorblax on a quiet Sunday.")


def test_served_over_http_gives_the_in_process_metrics(compact_run, compact_export, tmp_path):
    from stylevla.eval.serve import create_app

    spec = f"compact:{compact_run}"
    local_dir = tmp_path / "local"
    run_predictions(compact_export, "test", make_runner(spec), local_dir)
    with LocalServer(create_app(make_runner(spec), spec)) as url:
        client = make_runner(f"openai:{spec}", base_url=url)
        run_predictions(compact_export, "test", client, tmp_path / "served", concurrency=2)
    local = evaluate_run(local_dir, compact_export, figures=False)["overall"]
    served = evaluate_run(tmp_path / "served", compact_export, figures=False)["overall"]
    for key in ("score", "ade", "fde", "kce", "psr_all", "mr_all", "mae_v", "mae_heading"):
        assert served[key] == pytest.approx(local[key], rel=1e-9, abs=1e-12), key
    raws = load_predictions(local_dir)
    assert {k: v["raw"] for k, v in load_predictions(tmp_path / "served").items()} == {
        k: v["raw"] for k, v in raws.items()
    }


def test_config_errors_are_clear(compact_export, tmp_path):
    with pytest.raises(ValueError, match="variant"):
        main_train(CONFIG, compact_overrides(compact_export, tmp_path, variant="ce+reg"))
    with pytest.raises(ValueError, match="export_dir"):
        main_train(CONFIG, [f"out_dir={tmp_path}"])
    with pytest.raises(ValueError, match="unknown config key"):
        main_train(CONFIG, compact_overrides(compact_export, tmp_path, lora_r=8))
    with pytest.raises(ValueError, match="is a BEV export but the config says view: fpv"):
        main_train("configs/train/compact_fpv.yaml", compact_overrides(compact_export, tmp_path))


def test_ablation_trains_each_variant_once_and_writes_one_table(compact_export, tmp_path):
    from stylevla.experiments.ablate import run_ablation

    overrides = compact_overrides(compact_export, tmp_path / "unused", max_steps=8, logging_steps=1)
    report = run_ablation(CONFIG, ["reg", "reg+pikc"], [None], overrides, tmp_path / "abl")
    text = report.read_text()
    assert "| reg | all |" in text and "| reg+pikc | all |" in text
    assert (tmp_path / "abl" / "ablation.png").stat().st_size > 0
    assert (tmp_path / "abl" / "report" / "report.md").is_file()
    data = json.loads((tmp_path / "abl" / "ablation.json").read_text())
    assert [r["variant"] for r in data["runs"]] == ["reg", "reg+pikc"]
    assert all(r["score"] is not None for r in data["runs"])
    # the same seed and data order: the first logged batch loss differs only by the PIKC term
    a = read_log(tmp_path / "abl" / "runs" / "reg" / "train_log.jsonl")[0]
    b = read_log(tmp_path / "abl" / "runs" / "reg+pikc" / "train_log.jsonl")[0]
    assert a["loss_reg"] == pytest.approx(b["loss_reg"], rel=1e-6)
    stamp = (tmp_path / "abl" / "runs" / "reg" / "final" / "model.pt").stat().st_mtime_ns
    run_ablation(CONFIG, ["reg", "reg+pikc"], [None], overrides, tmp_path / "abl")
    assert (tmp_path / "abl" / "runs" / "reg" / "final" / "model.pt").stat().st_mtime_ns == stamp


def test_style_heads_learn_every_styles_future_and_answer_by_the_command(compact_export, tmp_path):
    from stylevla.compact.data import load_image, load_split
    from stylevla.compact.text import CommandEncoder
    from stylevla.compact.train import _style_tensors, _tensors
    from stylevla.export.prompts import counterfactual_command, with_command
    from stylevla.styles import STYLES

    split = load_split(compact_export, "train", 32)
    samples = load_samples(compact_export, "train")
    data = _tensors(split, CommandEncoder(), 6)
    both = _style_tensors(data, split, 6, "all")
    own = _style_tensors(data, split, 6, "own")
    assert own.style_avail.sum(dim=1).eq(1).all()  # "own": the commanded style's head only
    assert both.style_avail.sum() > own.style_avail.sum()  # "all": the other styles' too
    for i, s in enumerate(samples):
        j = STYLES.index(s.meta["style"])
        assert int(both.style_idx[i]) == j and bool(both.style_avail[i, j])
        assert torch.equal(both.style_target[i, j], data.target[i])  # its own: the answer
        for k, style in enumerate(STYLES):  # the others: the export's style_futures
            future = s.meta["style_futures"].get(style)
            if k != j and future is not None:
                assert np.allclose(both.style_target[i, k].numpy(), future, atol=1e-5)

    run = main_train(
        CONFIG,
        compact_overrides(compact_export, tmp_path / "heads", style_heads="true", max_steps=60),
    )
    log = read_log(run / "train_log.jsonl")
    style_loss = [r["loss_style"] for r in log]
    assert np.mean(style_loss[-2:]) < np.mean(style_loss[:2])  # the classifier learns the words
    assert all(0.0 <= r["val_style_acc"] <= 1.0 for r in log if "val_ade" in r)
    runner = CompactRunner(run)
    assert runner.model.config.style_heads
    sample = load_samples(compact_export, "test")[0]
    answers = {}
    for style in ("sporty", "safety"):
        command = counterfactual_command(style, sample.id, 0)
        prompt = with_command(sample.prompt, sample.meta["command"], command)
        answers[style] = runner.answer_arrays([prompt], [load_image(sample.image_path, 32)])[0]
        assert parse_answer(answers[style], 3.0).ok
    assert answers["sporty"] != answers["safety"]  # another command, another head's answer
    model, norm, encoder = load_model(run)
    save_model(
        tmp_path / "copy",
        model,
        norm,
        encoder,
        load_compact_config(None, [f"export_dir={compact_export}"]),
    )
    assert CompactRunner(tmp_path / "copy").predict(sample) == runner.predict(sample)


def test_style_other_share_keeps_the_own_pairs_and_a_share_of_the_others(compact_export):
    from stylevla.compact.data import load_split
    from stylevla.compact.model import CompactModelConfig, CompactVLA
    from stylevla.compact.text import CommandEncoder
    from stylevla.compact.train import _style_head_batch, _style_tensors, _tensors
    from stylevla.train.data import Normalizer

    split = load_split(compact_export, "train", 32)
    data = _tensors(split, CommandEncoder(), 6)
    data = _style_tensors(data, split, 6, "all")
    data.style_target_norm = (
        Normalizer()
        .fit((data.target - data.prior).numpy())
        .normalize(data.style_target - data.prior[:, None])
    )
    model = CompactVLA(CompactModelConfig(style_heads=True, image_size=32, channels=(8, 8, 8, 8)))
    n = len(split)
    counts = {}
    for share in (0.0, 0.5, 1.0):
        torch.manual_seed(0)
        pred, _, target, _, rows, extra = _style_head_batch(model, data, 1.0, share)
        counts[share] = len(pred)
        assert len(target) == len(pred) == len(rows.prior) and "loss_style" in extra
    assert counts[0.0] == n  # only the commanded style's own future
    assert counts[1.0] == int(data.style_avail.sum())
    assert counts[0.0] < counts[0.5] < counts[1.0]
    with pytest.raises(ValueError, match="style_other_share"):
        load_compact_config(None, [f"export_dir={compact_export}", "style_other_share=1.5"])
