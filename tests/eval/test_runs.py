"""Runners, resumable prediction runs, the OpenAI-compatible server and the tiny HF model path,
on a small real export (``tests/export`` fixtures + ``export_dataset``)."""

from __future__ import annotations

import json
import threading
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from stylevla.eval.parse import FAILURES, parse_answer
from stylevla.eval.run import load_predictions, rescore_predictions, run_predictions
from stylevla.eval.runners import Runner, make_runner
from stylevla.eval.runners.baselines import BASELINES
from stylevla.eval.samples import EvalSample, load_samples
from stylevla.export.answer import parse_answer_strict
from stylevla.export.llava import export_dataset
from stylevla.export.prompt_parse import parse_prompt
from stylevla.kinematics import constant_acceleration, ctra, fit_yaw_rate, fit_yaw_rates

from ..export.conftest import build_export_data
from ..serving import LocalServer as _Server
from ..serving import free_port as _free_port

SECRET = "sk-test-very-secret-value-0123456789"


@pytest.fixture(scope="module")
def export_dir(tmp_path_factory) -> Path:
    """A 3 s BEV export with 4 test samples."""
    root = tmp_path_factory.mktemp("eval_export")
    build_export_data(root / "data", n_scenarios=4, steps=1)
    export_dataset(
        root / "data", root / "export", horizon=3.0, include_all=True, ratios=(0.5, 0.25, 0.25)
    )
    return root / "export"


@pytest.fixture(scope="module")
def samples(export_dir) -> list[EvalSample]:
    out = load_samples(export_dir, "test")
    assert len(out) >= 3
    return out


class Counting(Runner):
    """Wraps a real runner, counting calls; ``fail_once`` ids raise on their first call."""

    def __init__(self, inner: Runner, fail_once: set[str] | None = None) -> None:
        super().__init__(inner.name, inner.settings)
        self.inner = inner
        self.asked: list[str] = []
        self.fail_once = set(fail_once or ())
        self._lock = threading.Lock()

    def predict(self, sample: EvalSample) -> str:
        with self._lock:
            self.asked.append(sample.id)
            if sample.id in self.fail_once:
                self.fail_once.discard(sample.id)
                raise RuntimeError("transient failure")
        return self.inner.predict(sample)

    def predict_messages(self, messages: list[dict[str, Any]]) -> str:
        return self.inner.predict_messages(messages)


# --------------------------------------------------------------------------- samples, baselines
def test_load_samples(export_dir, samples):
    s = samples[0]
    assert not s.prompt.startswith("<image>") and "Ego Vehicle History" in s.prompt
    assert s.image_path.is_file() and s.horizon == 3.0
    assert len(load_samples(export_dir, "test", limit=2)) == 2
    with pytest.raises(FileNotFoundError):
        load_samples(export_dir / "nowhere", "test")


def test_ground_truth_returns_the_answer(samples):
    runner = make_runner("baseline:ground-truth")
    for s in samples:
        assert runner.predict(s) == s.answer


def test_ground_truth_scores_one_where_its_kinematics_are_consistent(export_dir, tmp_path):
    """The fixture's futures are exact constant-acceleration lines, so the paper's KCE of the
    ground truth is 0 and the sanity check is exactly 1.0 in both score forms (on planner data
    the ground truth's own KCE lowers S_consist: docs/evaluation.md)."""
    from stylevla.eval.evaluate import evaluate_run

    run_predictions(export_dir, "test", make_runner("baseline:ground-truth"), tmp_path)
    overall = evaluate_run(tmp_path, export_dir, figures=False)["overall"]
    assert overall["kce"] == pytest.approx(0.0, abs=0.01)  # answers are rounded to 2 decimals
    assert overall["score"] == pytest.approx(1.0, abs=1e-3)
    assert overall["score_table"] == pytest.approx(1.0, abs=1e-3)
    assert overall["psr_all"] == 1.0 and overall["mr_all"] == 0.0


@pytest.mark.parametrize("name", [b for b in BASELINES if b != "ground-truth"])
def test_physics_baselines_parse_with_the_right_length(samples, name):
    runner = make_runner(f"baseline:{name}")
    for s in samples:
        text = runner.predict(s)
        res = parse_answer(text, s.horizon)
        assert res.ok, res.detail
        assert res.states.shape == (round(s.horizon / 0.5), 5)
        parse_answer_strict(text)  # canonical form, like the training answers
        assert np.all(np.diff(res.states[:, 0]) > 0)  # moving forward (v > 0 in the fixture)


def test_constant_velocity_reproduces_straight_motion(samples):
    s = samples[0]
    hist = parse_prompt(s.prompt).history
    v = hist[-1, 3]
    states = parse_answer(make_runner("baseline:constant-velocity").predict(s), 3.0).states
    t = np.arange(1, 7) * 0.5
    np.testing.assert_allclose(states[:, 0], v * t, atol=0.006)
    np.testing.assert_allclose(states[:, 1:], np.tile([0.0, v, 0.0, 0.0], (6, 1)), atol=1e-9)
    assert parse_prompt(s.prompt).horizon == 3.0


def test_constant_acceleration_and_ctra_physics():
    th = np.arange(-5, 1) * 0.1
    omega, v0 = 0.2, 10.0
    hist = np.stack([th, v0 * th, 0 * th, np.full(6, v0), np.full(6, 0.0), omega * th], 1)
    rows = ctra(hist[-1, 1:], fit_yaw_rate(hist[:, 0], hist[:, 5]), 6)
    t = np.arange(1, 7) * 0.5
    r = v0 / omega  # a circle arc of radius v/ω from the origin, heading 0
    np.testing.assert_allclose(rows[:, 0], r * np.sin(omega * t), atol=1e-3)
    np.testing.assert_allclose(rows[:, 1], r * (1 - np.cos(omega * t)), atol=1e-3)
    np.testing.assert_allclose(rows[:, 4], omega * t, atol=1e-9)
    braking = hist.copy()
    braking[:, 4] = -4.0  # straight, stops after 2.5 s at 12.5 m and stays
    braking[:, 5] = 0.0
    ca = constant_acceleration(braking[-1, 1:], 6)
    np.testing.assert_allclose(ca[:, 0], [4.5, 8.0, 10.5, 12.0, 12.5, 12.5], atol=1e-9)
    assert ca[-1, 2] == 0.0 and ca[-1, 3] == 0.0
    np.testing.assert_allclose(ctra(braking[-1, 1:], 0.0, 6)[:, 0], ca[:, 0], atol=1e-6)


def test_yaw_rate_fit_over_a_batch_equals_the_fit_of_each_history():
    rng = np.random.default_rng(3)
    t = np.tile(np.arange(-5, 1) * 0.1, (200, 1))
    omega = rng.uniform(-2, 2, 200)
    start = rng.uniform(-np.pi, np.pi, 200)
    h = np.angle(np.exp(1j * (start[:, None] + omega[:, None] * t)))  # wrapped to ±π
    h[rng.random(h.shape) < 0.2] = np.nan  # missing headings are left out of the fit
    h[0, :5] = np.nan  # one finite heading: no slope
    t[1, :] = 0.0  # no spread in t: no slope
    batch = fit_yaw_rates(t, h)
    hist = np.zeros((200, 6, 6))
    hist[..., 0], hist[..., 5] = t, h
    np.testing.assert_allclose(
        batch, [fit_yaw_rate(x[:, 0], x[:, 5]) for x in hist], rtol=1e-12, atol=1e-15
    )
    assert batch[0] == 0.0 and batch[1] == 0.0
    full = np.isfinite(h).sum(axis=1) >= 2
    full[:2] = False
    np.testing.assert_allclose(batch[full], omega[full], atol=1e-9)  # through the ±π wrap


# --------------------------------------------------------------------------- resumable runs
def test_run_resumes_and_retries_errors(export_dir, samples, tmp_path):
    run_dir = tmp_path / "run"
    first = samples[1].id
    runner = Counting(make_runner("baseline:constant-velocity"), fail_once={first})
    summary = run_predictions(export_dir, "test", runner, run_dir, concurrency=2)
    assert summary["asked"] == len(samples) and summary["errors"] == 1
    preds = load_predictions(run_dir)
    assert preds[first]["failure"] == "error" and preds[first]["raw"] is None
    assert "transient failure" in preds[first]["error"]

    runner.asked.clear()  # rerun: only the error is asked again
    summary = run_predictions(export_dir, "test", runner, run_dir)
    assert runner.asked == [first] and summary["skipped"] == len(samples) - 1
    runner.asked.clear()
    run_predictions(export_dir, "test", runner, run_dir)
    assert runner.asked == []

    preds = load_predictions(run_dir)
    assert set(preds) == {s.id for s in samples}
    for s in samples:
        rec = preds[s.id]
        assert rec["ok"] and len(rec["states"]) == 6 and rec["failure"] is None
        assert rec["style"] == s.meta["style"] and rec["model"] == "baseline:constant-velocity"
        assert rec["seconds"] >= 0 and rec["attempts"] == 1 and rec["error"] is None
    meta = json.loads((run_dir / "meta.json").read_text())
    assert meta["model"] == "baseline:constant-velocity" and meta["horizon"] == 3.0
    assert meta["n"] == len(samples) and meta["finished"] and len(meta["sessions"]) == 3
    with pytest.raises(ValueError, match="holds predictions"):
        run_predictions(export_dir, "test", make_runner("baseline:ctra"), run_dir)


def test_run_continues_after_a_kill(export_dir, samples, tmp_path):
    run_dir = tmp_path / "run"
    runner = Counting(make_runner("baseline:ctra"))
    run_predictions(export_dir, "test", runner, run_dir)
    path = run_dir / "predictions.jsonl"
    lines = path.read_text().splitlines(keepends=True)
    path.write_text("".join(lines[:2]) + lines[2][: len(lines[2]) // 2])  # killed mid-line
    runner.asked.clear()
    summary = run_predictions(export_dir, "test", runner, run_dir)
    assert sorted(runner.asked) == sorted(s.id for s in samples[2:])
    assert summary["skipped"] == 2
    records = [json.loads(line) for line in path.read_text().splitlines()]
    assert sorted(r["id"] for r in records) == sorted(s.id for s in samples)


def test_rescore_uses_the_raw_text(export_dir, samples, tmp_path):
    run_dir = tmp_path / "run"
    run_predictions(export_dir, "test", make_runner("baseline:ground-truth"), run_dir)
    path = run_dir / "predictions.jsonl"
    recs = [json.loads(line) for line in path.read_text().splitlines()]
    recs[0]["raw"] = "no answer here"
    path.write_text("".join(json.dumps(r) + "\n" for r in recs))
    assert rescore_predictions(run_dir, export_dir, "test") == len(samples)
    preds = load_predictions(run_dir)
    assert preds[recs[0]["id"]]["failure"] == "no_json"
    assert all(preds[r["id"]]["ok"] for r in recs[1:])


def test_eval_rescore_reparses_without_asking(export_dir, samples, tmp_path):
    import subprocess
    import sys

    run_dir = tmp_path / "run"
    run_predictions(export_dir, "test", make_runner("baseline:ground-truth"), run_dir)
    path = run_dir / "predictions.jsonl"
    recs = [json.loads(line) for line in path.read_text().splitlines()]
    for rec in recs:  # as if an older parser had refused every answer
        rec.update(ok=False, states=None, failure="wrong_schema")
    path.write_text("".join(json.dumps(r) + "\n" for r in recs))
    cmd = [sys.executable, "-m", "stylevla", "eval", str(export_dir), "--split", "test",
           "--model", "baseline:ground-truth", "--out", str(run_dir), "--rescore"]  # fmt: skip
    res = subprocess.run(cmd, capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    assert f"{len(recs)} answers re-parsed" in res.stdout
    assert all(r["ok"] for r in load_predictions(run_dir).values())
    metrics = json.loads((run_dir / "metrics.json").read_text())
    assert metrics["overall"]["generation_rate"] == 1.0
    missing = subprocess.run([*cmd[:-3], "--out", str(tmp_path / "none"), "--rescore"],
                             capture_output=True, text=True)  # fmt: skip
    assert missing.returncode == 2 and "nothing" not in missing.stdout


# --------------------------------------------------------------------------- serving
def test_served_baseline_matches_in_process(export_dir, samples, tmp_path, monkeypatch):
    import httpx

    from stylevla.eval.serve import create_app

    monkeypatch.setenv("STYLEVLA_TEST_KEY", SECRET)
    spec = "baseline:constant-velocity"
    with _Server(create_app(make_runner(spec), spec)) as url:
        models = httpx.get(f"{url}/models").json()
        assert models["data"][0]["id"] == spec
        runner = make_runner(
            f"openai:{spec}", base_url=url, api_key_env="STYLEVLA_TEST_KEY", rate_limit=50.0
        )
        assert SECRET not in json.dumps(runner.settings)
        run_dir = tmp_path / "served"
        summary = run_predictions(export_dir, "test", runner, run_dir, concurrency=3)
        assert summary["ok"] == len(samples)
        bad = httpx.post(f"{url}/chat/completions", json={"model": spec, "messages": []})
        assert bad.status_code == 400 and "error" in bad.json()
    local = make_runner(spec)
    preds = load_predictions(run_dir)
    for s in samples:
        assert preds[s.id]["raw"] == local.predict(s)
        assert preds[s.id]["model"] == f"openai:{spec}"
    for path in run_dir.rglob("*"):
        if path.is_file():
            assert SECRET not in path.read_text(encoding="utf-8")
    meta = json.loads((run_dir / "meta.json").read_text())
    assert meta["settings"]["api_key_env"] == "STYLEVLA_TEST_KEY"
    assert meta["settings"]["temperature"] == 0.0


def test_served_ground_truth_looks_up_the_export(export_dir, samples, tmp_path):
    from stylevla.eval.serve import create_app

    spec = "baseline:ground-truth"
    with _Server(create_app(make_runner(spec, export_dir=export_dir), spec)) as url:
        runner = make_runner(f"openai:{spec}", base_url=url, max_retries=0)
        run_predictions(export_dir, "test", runner, tmp_path / "gt", limit=2)
    preds = load_predictions(tmp_path / "gt")
    assert [preds[s.id]["raw"] for s in samples[:2]] == [s.answer for s in samples[:2]]


def test_openai_runner_writes_no_line_for_an_unreachable_server(export_dir, tmp_path):
    from stylevla.eval.runners.openai_runner import EndpointError

    runner = make_runner(
        "openai:nothing", base_url=f"http://127.0.0.1:{_free_port()}/v1",
        max_retries=1, backoff=0.01, timeout=2.0,
    )  # fmt: skip
    with pytest.raises(EndpointError, match="cannot connect"):
        run_predictions(export_dir, "test", runner, tmp_path / "down", limit=1)
    assert runner.last_attempts() == 2 and load_predictions(tmp_path / "down") == {}


# --------------------------------------------------------------------------- local HF model
@pytest.fixture(scope="module")
def tiny_model(tmp_path_factory) -> Path:
    from stylevla.train.tiny import build_tiny_qwen_vl

    return build_tiny_qwen_vl(tmp_path_factory.mktemp("tiny") / "qwen2_5_vl")


def test_tiny_hf_model_runs_and_outputs_are_classified(export_dir, tiny_model, tmp_path):
    runner = make_runner(f"hf:{tiny_model}", max_new_tokens=24)
    summary = run_predictions(export_dir, "test", runner, tmp_path / "hf", limit=2)
    assert summary["asked"] == 2 and summary["errors"] == 0
    for rec in load_predictions(tmp_path / "hf").values():
        assert isinstance(rec["raw"], str)
        assert rec["ok"] or rec["failure"] in FAILURES
        assert (rec["states"] is not None) == rec["ok"]
    assert runner.settings["do_sample"] is False


def test_tiny_hf_model_with_lora_adapter_and_messages(export_dir, samples, tiny_model, tmp_path):
    import torch
    from peft import LoraConfig, get_peft_model
    from transformers import AutoModelForImageTextToText

    from stylevla.eval.runners.base import sample_messages

    base = AutoModelForImageTextToText.from_pretrained(tiny_model)
    lora = get_peft_model(base, LoraConfig(r=2, target_modules=["q_proj", "v_proj"]))
    torch.manual_seed(1)
    for name, p in lora.named_parameters():
        if "lora_B" in name:
            p.data.normal_()  # a non-trivial adapter
    lora.save_pretrained(tmp_path / "adapter")
    runner = make_runner(f"hf:{tiny_model}:{tmp_path / 'adapter'}", max_new_tokens=8)
    assert runner.settings["adapter"] == str(tmp_path / "adapter")
    s = samples[0]
    assert runner.predict_messages(sample_messages(s)) == runner.predict(s)
    assert isinstance(runner.predict(s), str)
