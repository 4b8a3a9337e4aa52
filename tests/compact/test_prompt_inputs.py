"""Reading a prompt's numbers back: every section of a real BEV and FPV prompt."""

from __future__ import annotations

import math

import numpy as np
import pytest

from stylevla.compact.prompt_inputs import (
    AGENT_FEATURES,
    BASE_STATE_DIM,
    HISTORY_FEATURES,
    LEAD_CLIP_DECEL,
    LEAD_CLIP_INV_TTC,
    LEAD_FEATURES,
    LEAD_MIN_GAP_M,
    LEAD_RANGE_M,
    LEAD_STATE_DIM,
    MIRROR_SIGNS,
    ROUTE_FEATURES,
    STATE_VECTOR_DIM,
    state_vector,
    state_vectors,
)
from stylevla.constants import EGO_LENGTH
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
    row["agents"].append(_agent(20.0, 0.6, 3.0, heading=0.05))  # a lead, on a curving path
    mirrored = {**row, "ego_history": (hist * [1, 1, -1, 1, 1, -1]).tolist()}
    mirrored["agents"] = [{**a, "y": -a["y"], "heading": -a["heading"]} for a in row["agents"]]
    mirrored["goal"] = {**row["goal"], "y": -row["goal"]["y"]}
    vec = state_vector(parse_prompt(bev_prompt(row, "Comfort please.")))
    want = state_vector(parse_prompt(bev_prompt(mirrored, "Comfort please.")))
    np.testing.assert_allclose(vec * MIRROR_SIGNS, want, atol=1e-6)
    assert (vec * MIRROR_SIGNS != vec).any()
    assert vec[BASE_STATE_DIM] == 1.0  # the lead block reads the same on either side


def _lead(row) -> np.ndarray:
    return state_vector(parse_prompt(bev_prompt(row, "Drive.")))[BASE_STATE_DIM:LEAD_STATE_DIM]


def _agent(x: float, y: float, v: float, heading: float = 0.0, **kw) -> dict:
    return {"id": 1, "type": "car", "x": x, "y": y, "v": v, "heading": heading,
            "length": 4.0, "width": 1.8, **kw}  # fmt: skip


def test_the_lead_is_the_nearest_agent_in_the_corridor_ahead(row):
    v0 = row["ego_history"][-1][3]
    row["agents"] = [
        _agent(10.0, -3.5, 0.0),  # nearer, but in the next lane
        _agent(-8.0, 0.0, 9.0),  # behind
        _agent(20.0, 0.5, 3.0),  # the lead
        _agent(28.0, 0.0, 2.0),  # ahead of the lead
    ]
    gap = 20.0 - 0.5 * (4.0 + EGO_LENGTH)
    closing = v0 - 3.0
    np.testing.assert_allclose(
        _lead(row),
        [1.0, gap, 3.0, closing, closing / gap, closing**2 / (2 * gap)],
        rtol=1e-5,
    )
    assert len(_lead(row)) == LEAD_FEATURES


def test_the_corridor_follows_the_arc_the_ego_is_on(row):
    """A left turn at 0.3 rad/s: the agent on the arc 20 m ahead is the lead, the one straight
    ahead is off the road the ego is on (and a wider truck still counts as in it)."""
    hist = np.asarray(row["ego_history"], dtype=float)
    hist[:, 5] = 0.3 * hist[:, 0]  # heading = ω t, the history's fitted yaw rate ω
    row["ego_history"] = hist.tolist()
    kappa = 0.3 / hist[-1, 3]
    on_arc = 0.5 * kappa * 20.0**2
    row["agents"] = [_agent(15.0, 0.0, 0.0), _agent(20.0, on_arc - 0.4, 5.0, heading=0.4)]
    lead = _lead(row)
    assert lead[0] == 1.0 and lead[1] == pytest.approx(20.0 - 0.5 * (4.0 + EGO_LENGTH), abs=1e-4)
    assert lead[2] == pytest.approx(5.0 * math.cos(0.4 - kappa * 20.0), abs=1e-4)


def test_no_lead_reads_as_nothing_closing(row):
    v0 = row["ego_history"][-1][3]
    want = [0.0, LEAD_RANGE_M, v0, 0.0, 0.0, 0.0]
    np.testing.assert_allclose(_lead(row), want, rtol=1e-6)  # the truck is in the next lane
    fpv = state_vector(parse_prompt(fpv_prompt(row, "Drive.")))[BASE_STATE_DIM:LEAD_STATE_DIM]
    np.testing.assert_allclose(fpv, want, rtol=1e-6)  # FPV prompts list nobody
    row["agents"] = [_agent(12.0, 0.0, 20.0)]  # a faster lead: not closing
    lead = _lead(row)
    assert lead[0] == 1.0 and lead[3] < 0 and lead[4] == 0.0 and lead[5] == 0.0
    row["agents"] = [_agent(4.0, 0.0, 0.0)]  # overlapping: the gap is 0, the rest clipped
    lead = _lead(row)
    assert lead[1] == 0.0 and v0 / LEAD_MIN_GAP_M > LEAD_CLIP_INV_TTC
    assert lead[4] == LEAD_CLIP_INV_TTC and lead[5] == LEAD_CLIP_DECEL


def test_the_route_block_reads_the_route_section_and_mirrors_its_y():
    from stylevla.export.prompts import ROUTE_TEMPLATE

    row = dict(
        make_row(), route={"speed": 8.33, "points": [[9.9, 1.2], [19.0, 4.5], [30.0, 200.0]]}
    )
    vec = state_vector(parse_prompt(bev_prompt(row, "Drive.", ROUTE_TEMPLATE), ROUTE_TEMPLATE))
    assert ROUTE_FEATURES == 8 and vec.shape == (STATE_VECTOR_DIM,)
    np.testing.assert_allclose(
        vec[LEAD_STATE_DIM:], [1.0, 8.33, 9.9, 1.2, 19.0, 4.5, 30.0, 150.0], rtol=1e-6
    )  # a far point is clipped like a far goal
    # the paper's prompt has no route: the block is all zeros, the rest unchanged
    plain = state_vector(parse_prompt(bev_prompt(row, "Drive.")))
    assert not plain[LEAD_STATE_DIM:].any()
    np.testing.assert_array_equal(plain[:LEAD_STATE_DIM], vec[:LEAD_STATE_DIM])
    # mirrored left to right, the route's y change sign and nothing else of the block does
    np.testing.assert_array_equal(MIRROR_SIGNS[LEAD_STATE_DIM:], [1, 1, 1, -1, 1, -1, 1, -1])
