"""The command-response test: counterfactual queries on identical states, its metric, its
references and its resumable run — on a small real export whose styles' futures differ."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from PIL import Image

from stylevla.dataset.store import DatasetStore
from stylevla.eval.command_response import (
    FEATURES,
    TOLERANCE,
    command_response,
    future_identification,
    response_features,
)
from stylevla.eval.counterfactual import (
    DISTINCT_ADE_M,
    counterfactual_queries,
    counterfactual_sample,
    is_distinct,
    queried_states,
    split_query_id,
)
from stylevla.eval.evaluate import evaluate_run
from stylevla.eval.run import load_predictions, run_predictions
from stylevla.eval.runners import Runner, make_runner
from stylevla.eval.samples import EvalSample, load_samples
from stylevla.export.llava import export_dataset
from stylevla.export.prompts import HELD_OUT_COMMANDS, STYLE_COMMANDS
from stylevla.styles import STYLES

from ..dataset.conftest import make_row
from ..serving import LocalServer

#: Per style: acceleration (m/s²), its 2 Hz wobble (jerk), lateral drift at 3 s (m). Chosen so
#: the five features order the styles differently (no feature is a copy of another).
STYLE_MOTION = {
    "default": (0.40, 0.05, 0.0),
    "balanced": (0.10, 0.20, 0.6),
    "comfort": (0.00, 0.00, 0.3),
    "sporty": (0.90, 0.45, -0.4),
    "safety": (-0.60, 0.10, 1.2),
}
N_SCENARIOS = 3


def style_future(v0: float, style: str, scale: float = 1.0) -> list[list[float]]:
    """(6, 6) future rows ``[t, x, y, v, a, heading]`` of ``style`` from speed ``v0``."""
    a0, wobble, drift = STYLE_MOTION[style]
    t = np.arange(1, 7) * 0.5
    a = scale * (a0 + wobble * np.sin(2.0 * t))
    v = v0 + np.cumsum(a * 0.5)
    x = np.cumsum(0.5 * (np.concatenate([[v0], v[:-1]]) + v) * 0.5)
    y = scale * drift * (t / 3.0) ** 2
    h = np.arctan2(np.gradient(y), np.gradient(x))
    return np.column_stack([t, x, y, v, a, h]).tolist()


def build_style_data(data_dir: Path) -> None:
    """N_SCENARIOS scenarios × 5 styles × 2 steps; step 1 of scenario 0 has the same future for
    every style (a state where the command makes no difference)."""
    store = DatasetStore(data_dir)
    for k in range(N_SCENARIOS):
        sid = f"ZAM_Command-{k}_1_T-1"
        shard = []
        for si, style in enumerate(STYLES):
            for step in range(2):
                v0 = 7.0 + 0.37 * k + 0.21 * si + 0.5 * step
                same = k == 0 and step == 1
                futures = {
                    s: style_future(v0, "comfort" if same else s, 1.0 + 0.1 * k) for s in STYLES
                }
                row = make_row(style, scenario_id=sid, step=step, v=v0, kept=True)
                row["future"] = futures[style]
                row["style_futures"] = {s: f for s, f in futures.items() if s != style}
                row["agents"] = [
                    {"id": 3, "type": "car", "x": 9.0 + k, "y": 2.5, "v": 6.0, "heading": 0.0,
                     "length": 4.5, "width": 1.8},
                    {"id": 4, "type": "bicycle", "x": 14.0, "y": -2.0 + 0.3 * si, "v": 3.0,
                     "heading": 0.1, "length": 1.8, "width": 0.6},
                ]  # fmt: skip
                rel = f"renders/bev/{row['instance_id']}.png"
                (data_dir / rel).parent.mkdir(parents=True, exist_ok=True)
                Image.new("RGB", (32, 32), (40 * si, 20 * k, 90)).save(data_dir / rel)
                row["bev_path"] = rel
                shard.append(row)
        store.write_shard(sid, shard)


@pytest.fixture(scope="module")
def export_dir(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("command")
    build_style_data(root / "data")
    export_dataset(
        root / "data", root / "export", horizon=3.0, include_all=True, ratios=(0.0, 0.0, 1.0)
    )
    return root / "export"


@pytest.fixture(scope="module")
def samples(export_dir) -> list[EvalSample]:
    return load_samples(export_dir, "test")


def _evaluated(export_dir: Path, model: str, run_dir: Path, **kw: Any) -> dict[str, Any]:
    run_predictions(export_dir, "test", make_runner(model, export_dir=export_dir), run_dir, **kw)
    return evaluate_run(run_dir, export_dir, figures=False)


# --------------------------------------------------------------------------- queries
def test_a_counterfactual_query_changes_only_the_command(samples):
    s = samples[0]
    own = s.meta["style"]
    other = next(x for x in STYLES if x != own)
    q = counterfactual_sample(s, other, seed=0)
    assert q.id == f"{s.id}@{other}" and split_query_id(q.id) == (s.id, other)
    assert q.image_path == s.image_path and q.meta["state_style"] == own
    assert q.meta["style"] == other and q.meta["counterfactual"] and q.meta["factual_id"] == s.id
    assert q.meta["command"] in STYLE_COMMANDS[other]
    before, after = s.prompt.split(s.meta["command"])
    assert q.prompt == before + q.meta["command"] + after  # only the command differs
    assert counterfactual_sample(s, other, seed=0) == q  # deterministic
    assert q.answer != s.answer and json.loads(q.answer)["states"][0]["t"] == 0.5


def test_held_out_commands_stay_held_out(samples):
    s = samples[0]
    held = HELD_OUT_COMMANDS[s.meta["style"]][1]
    meta = dict(s.meta, command=held)
    asked = EvalSample(
        s.id, s.image_path, s.prompt.replace(s.meta["command"], held), s.answer, meta
    )
    for style in STYLES:
        if style != s.meta["style"]:
            assert counterfactual_sample(asked, style).meta["command"] in HELD_OUT_COMMANDS[style]


def test_distinct_states_and_the_cap(samples):
    same = [s for s in samples if s.id.startswith("ZAM_Command-0_1_T-1") and s.id.endswith("0001")]
    assert same and not any(is_distinct(s.meta) for s in same)
    distinct = queried_states(samples, "distinct")
    assert len(distinct) == len(samples) - len(same)
    assert len(queried_states(samples, "all")) == len(samples)
    assert queried_states(samples, "none") == []
    capped = queried_states(samples, "distinct", limit=3)
    assert len(capped) == 3 and capped == queried_states(samples, "distinct", limit=3)
    assert len(counterfactual_queries(samples, "distinct", limit=3)) == 3 * 4
    with pytest.raises(ValueError, match="counterfactual mode"):
        queried_states(samples, "some")


# --------------------------------------------------------------------------- the metric
def test_a_command_blind_answer_scores_zero_and_failures_disagree():
    t = np.arange(1, 7) * 0.5
    gt = np.zeros((1, 2, 6, 5))
    gt[0, 0, :, 0], gt[0, 0, :, 2], gt[0, 0, :, 3] = 8 * t, 8.0, 0.0
    gt[0, 1, :, 0], gt[0, 1, :, 2] = 10 * t, 10.0 + np.sin(2 * t)
    gt[0, 1, :, 3], gt[0, 1, :, 1] = np.cos(3 * t), 0.5 * t
    agents = [[{"id": 1, "type": "car", "x": 12.0, "y": 3.0, "v": 5.0, "heading": 0.0}]]
    gt_f = response_features(gt, agents)
    both = np.ones((1, 2), dtype=bool)
    perfect = command_response(gt_f, gt_f, both, styles=STYLES[:2])
    assert perfect["pooled"]["cases"] == len(FEATURES) and perfect["pooled"]["rate"] == 1.0
    assert perfect["pooled"]["effect_size"] == pytest.approx(1.0)
    blind = np.repeat(gt_f[:, :1], 2, axis=1)  # the same answer to both commands: ties
    tied = command_response(blind, gt_f, both, styles=STYLES[:2])
    assert tied["pooled"]["rate"] == 0.0 and tied["pooled"]["effect_size"] == 0.0
    noisy = blind + np.array([0.0, 1e-3])[None, :, None] * np.sign(gt_f[:, 1:] - gt_f[:, :1])
    wobble = command_response(noisy, gt_f, both, styles=STYLES[:2])  # right sign, noise size
    assert wobble["pooled"]["rate"] == 0.0 and wobble["pooled"]["rate_any_difference"] == 1.0
    failed = command_response(gt_f, gt_f, np.array([[True, False]]), styles=STYLES[:2])
    assert failed["pooled"]["rate"] == 0.0 and failed["pooled"]["cases"] == len(FEATURES)
    assert failed["pooled"]["cases_answered"] == 0
    ident = future_identification(np.repeat(gt[:, :1], 2, axis=1), gt, both, both)
    assert ident["queries"] == 2 and ident["identified"] == 1  # a blind answer fits one future


def test_tolerances_sit_above_the_answer_rounding():
    from stylevla.eval.command_response import MARGIN

    rounding = {"mean_speed": 0.005, "rms_acceleration": 0.005, "rms_jerk": 0.02,
                "min_clearance": 0.0071, "lateral_offset": 0.005}  # fmt: skip
    for f, r in rounding.items():  # two rounded answers keep a difference beyond the margin
        assert TOLERANCE[f] - 2 * r > MARGIN * TOLERANCE[f], f
    assert min(TOLERANCE.values()) > 0.01 and DISTINCT_ADE_M > 0.01


# --------------------------------------------------------------------------- references
@pytest.mark.parametrize("name", ["constant-velocity", "constant-acceleration", "ctra"])
def test_physics_baselines_have_zero_command_response(export_dir, tmp_path, name):
    metrics = _evaluated(export_dir, f"baseline:{name}", tmp_path)
    response = metrics["command_response"]
    model = response["model"]
    assert response["states"] == 2 * N_SCENARIOS * 5 - 5 and response["failures"] == {}
    assert model["pooled"]["cases"] > 100 and model["pooled"]["rate"] == 0.0
    assert model["pooled"]["effect_size"] == 0.0
    assert all(f["rate"] == 0.0 for f in model["features"].values() if f["cases"])
    refs = response["references"]
    assert refs["oracle"]["pooled"]["rate"] == 1.0
    assert refs["rollout_style"]["pooled"]["rate"] == 0.0


def test_oracle_is_the_ceiling_and_the_rollout_reader_scores_zero(export_dir, tmp_path):
    oracle = _evaluated(export_dir, "baseline:oracle", tmp_path / "oracle")
    reader = _evaluated(export_dir, "baseline:rollout-style", tmp_path / "reader")
    o, r = oracle["command_response"]["model"], reader["command_response"]["model"]
    assert o["pooled"]["rate"] == 1.0 and o["pooled"]["effect_size"] == pytest.approx(1.0, abs=0.02)
    assert o["identification"]["rate"] == 1.0
    for f in FEATURES:
        assert o["features"][f]["cases"] > 0, f
    assert r["pooled"]["rate"] == 0.0 and r["pooled"]["effect_size"] == 0.0
    assert r["factual"]["score"] == o["factual"]["score"]  # reads the history perfectly
    assert reader["overall"]["score"] == oracle["overall"]["score"]
    assert r["counterfactual"]["score"] < o["counterfactual"]["score"] - 0.1
    assert o["counterfactual"]["score"] == pytest.approx(o["factual"]["score"], abs=0.02)


def test_unparsable_answers_count_as_disagreement(export_dir, tmp_path):
    run_dir = tmp_path / "run"
    run_predictions(export_dir, "test", make_runner("baseline:oracle"), run_dir)
    path = run_dir / "predictions.jsonl"
    lines = [json.loads(line) for line in path.read_text().splitlines()]
    broken = [rec for rec in lines if rec["counterfactual"]][:6]
    for rec in broken:
        rec.update(raw="I would rather not say.", ok=False, states=None, failure="no_json")
    path.write_text("".join(json.dumps(rec) + "\n" for rec in lines))
    metrics = evaluate_run(run_dir, export_dir, figures=False)
    response = metrics["command_response"]
    pooled = response["model"]["pooled"]
    assert response["failures"] == {"no_json": 6}
    assert pooled["cases"] == response["references"]["oracle"]["pooled"]["cases"]
    assert pooled["agree"] == pooled["cases_answered"] < pooled["cases"]
    assert metrics["counts"]["unknown_ids"] == 0


def test_served_references_answer_counterfactual_prompts(export_dir, samples, tmp_path):
    from stylevla.eval.serve import create_app

    spec = "baseline:oracle"
    with LocalServer(create_app(make_runner(spec, export_dir=export_dir), spec)) as url:
        client = make_runner(f"openai:{spec}", base_url=url, max_retries=0)
        summary = run_predictions(export_dir, "test", client, tmp_path / "served", concurrency=5)
    local = tmp_path / "local"
    run_predictions(export_dir, "test", make_runner(spec), local)
    served = {k: v["raw"] for k, v in load_predictions(tmp_path / "served").items()}
    assert summary["counterfactual"] == 4 * (len(samples) - 5) and summary["errors"] == 0
    assert served == {k: v["raw"] for k, v in load_predictions(local).items()}


# --------------------------------------------------------------------------- resume
class _SlowCounting(Runner):
    """A real runner behind the test server, slowed down so a run can be killed mid-way."""

    def __init__(self, inner: Runner, delay: float) -> None:
        super().__init__(inner.name, inner.settings)
        self.inner, self.delay = inner, delay
        self.prompts: list[str] = []
        self._lock = threading.Lock()

    def predict(self, sample: EvalSample) -> str:
        return self.inner.predict(sample)

    def predict_messages(self, messages: list[dict[str, Any]]) -> str:
        time.sleep(self.delay)
        with self._lock:
            self.prompts.append(json.dumps(messages[-1]["content"][-1]))
        return self.inner.predict_messages(messages)


def test_a_killed_counterfactual_eval_resumes_without_asking_again(export_dir, tmp_path):
    from stylevla.eval.serve import create_app

    backend = _SlowCounting(make_runner("baseline:constant-acceleration"), delay=0.15)
    run_dir = tmp_path / "run"
    pred_path = run_dir / "predictions.jsonl"
    with LocalServer(create_app(backend, "cf-test")) as url:
        env = dict(os.environ, STYLEVLA_NO_KEY="")
        cmd = [
            sys.executable, "-m", "stylevla", "eval", str(export_dir), "--split", "test",
            "--model", "openai:cf-test", "--base-url", url, "--api-key-env", "STYLEVLA_NO_KEY",
            "--out", str(run_dir), "--counterfactual", "distinct",
        ]  # fmt: skip
        proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            if pred_path.is_file() and len(pred_path.read_text().splitlines()) >= 12:
                break
            assert proc.poll() is None, proc.stdout.read().decode()
            time.sleep(0.05)
        proc.send_signal(signal.SIGKILL)
        out = proc.communicate()[0].decode()
        assert "requests to send" in out and "counterfactual queries on" in out
        answered = {rec["id"] for rec in load_predictions(run_dir).values()}
        assert 12 <= len(answered) < 2 * N_SCENARIOS * 5 * 5
        time.sleep(4 * backend.delay)  # the request in flight at the kill finishes on the server
        first = len(backend.prompts)
        client = make_runner("openai:cf-test", base_url=url, api_key_env="STYLEVLA_NO_KEY")
        plans = []
        summary = run_predictions(
            export_dir, "test", client, run_dir, concurrency=5, on_plan=plans.append
        )
    total = summary["n"] + summary["counterfactual"]
    assert summary["asked"] == total - len(answered) == plans[0]["requests"]
    assert len(backend.prompts) - first == total - len(answered)  # nothing answered is re-asked
    assert set(load_predictions(run_dir)) >= answered and len(load_predictions(run_dir)) == total
    metrics = evaluate_run(run_dir, export_dir, figures=False)
    assert metrics["command_response"]["model"]["pooled"]["rate"] == 0.0
    assert metrics["command_response"]["failures"] == {}


def test_report_shows_command_response_beside_the_references(export_dir, tmp_path):
    from stylevla.eval.evaluate import compare_runs

    runs = []
    for name in ("oracle", "constant-velocity"):
        run_dir = tmp_path / name
        run_predictions(export_dir, "test", make_runner(f"baseline:{name}"), run_dir)
        evaluate_run(run_dir, export_dir)
        runs.append(run_dir)
    text = (runs[0] / "report.md").read_text()
    assert "## Command response" in text and "rollout-style reader" in text
    assert (runs[0] / "figures" / "command_state.png").is_file()
    assert (runs[0] / "figures" / "command_response.png").is_file()
    report = compare_runs(runs, tmp_path / "report")
    text = report.read_text()
    assert "| baseline:oracle | 100.0 |" in text and "| baseline:constant-velocity | 0.0 |" in text
    rows = json.loads((tmp_path / "report" / "comparison.json").read_text())["runs"]
    assert [r["command_response"] for r in rows] == [1.0, 0.0]
    none_dir = tmp_path / "none"
    run_predictions(
        export_dir, "test", make_runner("baseline:ctra"), none_dir, counterfactual="none"
    )
    assert "command_response" not in evaluate_run(none_dir, export_dir, figures=False)
    assert "Not measured" in (none_dir / "report.md").read_text()
