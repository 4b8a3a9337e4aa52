"""Reading a prompt's numbers back: every section of a real BEV and FPV prompt."""

from __future__ import annotations

import math

import numpy as np
import pytest

from stylevla.compact.prompt_inputs import (
    AGENT_FEATURES,
    HISTORY_FEATURES,
    MIRROR_SIGNS,
    STATE_VECTOR_DIM,
    state_vector,
    state_vectors,
)
from stylevla.dataset.instance import HISTORY_STEPS, MAX_AGENTS
from stylevla.export.prompt_parse import parse_prompt
from stylevla.export.prompts import bev_prompt, fpv_prompt

from ..dataset.conftest import make_row


@pytest.fixture
def row():
    r = make_row("sporty", v=7.25, a=0.5, horizon_s=3.0)
    r["agents"] = [
        {"id": 7, "type": "truck", "x": 12.5, "y": -3.25, "v": 4.0, "heading": 0.125,
         "length": 9.5, "width": 2.5},
        {"id": 9, "type": "pedestrian", "x": -4.0, "y": 6.5, "v": 1.25, "heading": -1.5,
         "length": 0.5, "width": 0.5},
    ]  # fmt: skip
    r["goal"] = {"kind": "shape", "x": 55.5, "y": -2.25, "time_min_s": 2.0, "time_max_s": 9.5,
                 "v_min": 3.0, "v_max": None}  # fmt: skip
    return r


def test_bev_prompt_round_trip(row):
    command = "Drive in Sporty mode, brisk but safe."
    p = parse_prompt(bev_prompt(row, command))
    assert p.command == command
    assert p.horizon == 3.0
    assert p.history.shape == (len(row["ego_history"]), 6)
    assert p.current_speed == pytest.approx(row["ego_history"][-1][3], abs=0.005)
    assert [a["type"] for a in p.agents] == ["truck", "pedestrian"]
    assert p.agents[0]["x"] == 12.5 and p.agents[1]["heading"] == -1.5
    assert p.goal == {"kind": "shape", "x": 55.5, "y": -2.25, "time_min": 2.0,
                      "time_max": 9.5, "v_min": 3.0}  # fmt: skip


def test_state_vector_layout(row):
    vec = state_vector(parse_prompt(bev_prompt(row, "Comfort please.")))
    assert vec.shape == (STATE_VECTOR_DIM,) and vec.dtype == np.float32
    last = (HISTORY_STEPS - 1) * HISTORY_FEATURES
    assert vec[last + 2] == pytest.approx(row["ego_history"][-1][3], abs=0.005)
    assert vec[last + 5] == 1.0  # valid
    a0 = HISTORY_STEPS * HISTORY_FEATURES
    assert vec[a0] == 1.0 and vec[a0 + 1] == 12.5
    assert vec[a0 + 4] == pytest.approx(math.cos(0.125), abs=1e-6)
    assert vec[a0 + 2 * AGENT_FEATURES] == 0.0  # third agent slot empty
    g = a0 + MAX_AGENTS * AGENT_FEATURES
    assert list(vec[g : g + 2]) == [55.5, -2.25]
    assert vec[g + 3] == 1.0  # shape goal


def test_fpv_prompt_has_no_agents_and_missing_values_are_flagged(row):
    row["ego_history"][0][4] = None  # a missing acceleration prints as n/a
    p = parse_prompt(fpv_prompt(row, "Safety first."))
    assert p.agents == [] and p.command == "Safety first."
    vec = state_vector(p)
    assert len(row["ego_history"]) == HISTORY_STEPS
    assert vec[HISTORY_FEATURES - 1] == 0.0 and vec[2 * HISTORY_FEATURES - 1] == 1.0
    a0 = HISTORY_STEPS * HISTORY_FEATURES
    assert not vec[a0 : a0 + MAX_AGENTS * AGENT_FEATURES].any()
    assert np.isfinite(vec).all()


def test_a_prompt_without_history_is_an_error():
    with pytest.raises(ValueError, match="history"):
        parse_prompt("Style Command:\nDrive.")


def test_state_vectors_of_a_batch_equal_each_prompts_vector(row):
    other = make_row("comfort", v=3.5, a=-1.0, horizon_s=3.0)
    prompts = [
        parse_prompt(bev_prompt(row, "Comfort please.")),
        parse_prompt(fpv_prompt(other, "Sporty.")),
        parse_prompt(bev_prompt(other, "Safe.")),
    ]
    batch = state_vectors(prompts)
    assert batch.shape == (3, STATE_VECTOR_DIM) and batch.dtype == np.float32
    for vec, p in zip(batch, prompts, strict=True):
        np.testing.assert_array_equal(vec, state_vector(p))
    short = parse_prompt(bev_prompt(row, "x"))
    short = type(short)(**{**short.__dict__, "history": short.history[-3:]})
    mixed = state_vectors([prompts[0], short])  # histories of two lengths
    np.testing.assert_array_equal(mixed[1], state_vector(short))
    assert mixed[1, : (HISTORY_STEPS - 3) * HISTORY_FEATURES].tolist() == [0.0] * (
        (HISTORY_STEPS - 3) * HISTORY_FEATURES
    )


def test_mirror_signs_give_the_state_vector_of_the_mirrored_scene(row):
    hist = np.asarray(row["ego_history"], dtype=float)
    hist[:, 2] = [0.4, 0.3, 0.2, 0.15, 0.05, 0.0]
    hist[:, 5] = [0.05, 0.04, 0.03, 0.02, 0.01, 0.0]
    row["ego_history"] = hist.tolist()
    mirrored = {**row, "ego_history": (hist * [1, 1, -1, 1, 1, -1]).tolist()}
    mirrored["agents"] = [{**a, "y": -a["y"], "heading": -a["heading"]} for a in row["agents"]]
    mirrored["goal"] = {**row["goal"], "y": -row["goal"]["y"]}
    vec = state_vector(parse_prompt(bev_prompt(row, "Comfort please.")))
    want = state_vector(parse_prompt(bev_prompt(mirrored, "Comfort please.")))
    np.testing.assert_allclose(vec * MIRROR_SIGNS, want, atol=1e-6)
    assert (vec * MIRROR_SIGNS != vec).any()
