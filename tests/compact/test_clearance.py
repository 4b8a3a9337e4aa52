"""The clearance term: answers against the listed agents' constant-velocity paths, read from
real BEV prompts."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from stylevla.compact.clearance import clearance_penalty, intrusions, overlap_share
from stylevla.compact.prompt_inputs import state_vectors
from stylevla.constants import EGO_LENGTH
from stylevla.experiments.runs import main_train
from stylevla.export.prompt_parse import parse_prompt
from stylevla.export.prompts import bev_prompt
from stylevla.train.figures import read_log

from ..dataset.conftest import make_row
from .conftest import compact_overrides

CONFIG = "configs/train/compact_bev.yaml"
TIMES = 0.5 * np.arange(1, 7)


def _states(*agents: dict) -> torch.Tensor:
    """(1, D) state vector of a real BEV prompt listing ``agents`` (ego at 10 m/s)."""
    row = make_row("default", v=10.0, a=0.0, horizon_s=3.0)
    row["agents"] = [
        {"id": i, "type": "car", "length": 4.5, "width": 1.8, **a} for i, a in enumerate(agents)
    ]
    return torch.from_numpy(state_vectors([parse_prompt(bev_prompt(row, "Default."))]))


def _answer(x: np.ndarray, y: float = 0.0) -> torch.Tensor:
    """(1, 6, 5) answer along the x axis at positions ``x`` (the speeds their differences)."""
    out = np.zeros((1, 6, 5))
    out[0, :, 0] = x
    out[0, :, 1] = y
    out[0, :, 2] = np.gradient(x, 0.5)
    return torch.tensor(out, dtype=torch.float32)


def test_an_answer_into_a_stopped_car_overlaps_and_one_stopping_before_it_does_not():
    states = _states({"x": 20.0, "y": 0.0, "v": 0.0, "heading": 0.0})
    drive_on = _answer(10.0 * TIMES)  # 10 m/s for 3 s: through the car at 20 m
    brake = _answer(np.minimum(10.0 * TIMES - 1.5 * TIMES**2, 12.0))  # stops at 12 m
    assert intrusions(drive_on, states)[0, 0].tolist()[:2] == [0.0, 0.0]  # 5 and 10 m: clear
    assert float(intrusions(drive_on, states)[0, 0, 3]) > 1.0  # at 20 m: well inside
    assert float(clearance_penalty(drive_on, states)[0]) > 1.0
    assert float(clearance_penalty(brake, states)[0]) == 0.0
    assert overlap_share(torch.cat([drive_on, brake]), states.repeat(2, 1)) == 0.5


def test_a_car_ahead_at_the_same_speed_and_one_in_the_next_lane_are_clear():
    same_speed = _states({"x": EGO_LENGTH + 3.0, "y": 0.0, "v": 10.0, "heading": 0.0})
    next_lane = _states({"x": 8.0, "y": 3.5, "v": 0.0, "heading": 0.0})
    answer = _answer(10.0 * TIMES)
    assert float(clearance_penalty(answer, same_speed)[0]) == 0.0
    assert float(clearance_penalty(answer, next_lane)[0]) == 0.0
    slower = _states({"x": 8.0, "y": 0.0, "v": 8.0, "heading": 0.0})  # 3.5 m gap, closing 2 m/s
    depth = intrusions(answer, slower)[0, 0]
    assert depth[:3].tolist() == [0.0, 0.0, 0.0]  # the gap lasts 1.75 s
    assert depth[5] == pytest.approx(6.0 - (8.0 - 0.5 * 4.5 - 0.5 * EGO_LENGTH), abs=1e-4)


def test_a_headway_asks_for_the_gap_behind_a_car_at_the_same_speed():
    """With the constant-velocity planner's headway the zone behind the car grows to its speed
    times the headway by the horizon: a 3 m gap kept at 10 m/s is clear without it, and
    intrudes with 1 s from the mark where the zone outgrows the gap."""
    x0 = EGO_LENGTH + 3.0
    same_speed = _states({"x": x0, "y": 0.0, "v": 10.0, "heading": 0.0})
    answer = _answer(10.0 * TIMES)
    assert float(clearance_penalty(answer, same_speed, headway_s=0.0)[0]) == 0.0
    gap = x0 - 0.5 * (4.5 + EGO_LENGTH)
    zone = 10.0 * 1.0 * TIMES / 3.0  # kinematics.headway_zone
    expected = np.where(zone > gap, zone - gap, 0.0)
    depth = intrusions(answer, same_speed, headway_s=1.0)[0, 0].numpy()
    np.testing.assert_allclose(depth, expected, atol=0.01)  # the prompt writes 2 decimals
    assert expected[0] == 0.0 and expected[-1] > 6.0
    assert float(clearance_penalty(answer, same_speed, headway_s=1.0)[0]) > 0.0
    # a stopped car has no zone: the headway changes nothing there
    stopped = _states({"x": 20.0, "y": 0.0, "v": 0.0, "heading": 0.0})
    assert torch.equal(intrusions(answer, stopped, 1.0), intrusions(answer, stopped, 0.0))


def test_cars_behind_and_oncoming_are_not_counted():
    """Moved on at constant velocity they run into the ego; no answer of the ego's causes it."""
    behind = _states({"x": -8.0, "y": 0.0, "v": 20.0, "heading": 0.0})
    oncoming = _states({"x": 40.0, "y": 0.0, "v": 10.0, "heading": np.pi})
    answer = _answer(10.0 * TIMES)
    assert float(clearance_penalty(answer, behind)[0]) == 0.0
    assert float(clearance_penalty(answer, oncoming)[0]) == 0.0
    ahead = _states({"x": 8.0, "y": 0.0, "v": 0.0, "heading": 0.0})
    assert float(clearance_penalty(answer, ahead)[0]) > 0.0


def test_the_gradient_moves_the_answer_back_from_the_car():
    states = _states({"x": 15.0, "y": 0.0, "v": 0.0, "heading": 0.0})
    answer = _answer(10.0 * TIMES).requires_grad_(True)
    clearance_penalty(answer, states).sum().backward()
    grad_x = answer.grad[0, :, 0]
    assert (grad_x >= 0).all() and float(grad_x.sum()) > 0  # descent lowers x: it brakes
    deep = _answer(np.array([5.0, 10.0, 14.0, 17.0, 19.0, 20.0]))  # up to 9.5 m into the car
    assert float(intrusions(deep, states)[0, 0, 3]) > float(intrusions(deep, states)[0, 0, 2]) > 0


def test_a_clearance_run_logs_the_term_and_the_validation_overlap(compact_export, tmp_path):
    out = main_train(
        CONFIG,
        compact_overrides(compact_export, tmp_path / "clr", clearance_weight=0.5, max_steps=10),
    )
    log = read_log(out / "train_log.jsonl")
    assert all(np.isfinite(r["loss_clearance"]) and r["loss_clearance"] >= 0 for r in log)
    assert all(0.0 <= r["val_overlap"] <= 1.0 for r in log if "val_ade" in r)
    assert json.loads((out / "compact_config.json").read_text())["clearance_weight"] == 0.5
    with pytest.raises(ValueError, match="clearance_weight"):
        main_train(CONFIG, compact_overrides(compact_export, tmp_path / "bad",
                                              clearance_weight=-1))  # fmt: skip


def test_fpv_runs_refuse_the_clearance_term(compact_fpv_export, tmp_path):
    """FPV prompts list no agents: the term would silently be 0."""
    with pytest.raises(ValueError, match="agent table"):
        main_train("configs/train/compact_fpv.yaml",
                   compact_overrides(compact_fpv_export, tmp_path / "fpv", clearance_weight=0.2))  # fmt: skip
    assert not (tmp_path / "fpv" / "final").exists()
