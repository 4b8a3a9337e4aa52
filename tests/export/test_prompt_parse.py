"""The prompt's one reader is the inverse of its writer: every template and paraphrase round-trips."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from stylevla.eval.prompt_opt import template_from_instruction
from stylevla.export.prompt_parse import (
    parse_prompt,
    sentence_regex,
    split_human_turn,
    strip_image_token,
)
from stylevla.export.prompts import (
    DEFAULT_TEMPLATE,
    HELD_OUT_COMMANDS,
    STYLE_COMMANDS,
    bev_prompt,
    fpv_prompt,
    human_turn,
)

from ..dataset.conftest import make_row

#: A wording that shares no sentence with the default one (headers, goal sentences and an answer
#: instruction without "to t = ... s" or "N future ego states").
REWORDED = dataclasses.replace(
    DEFAULT_TEMPLATE,
    history_header="Recent motion of our car ({history_s} s sampled at {history_hz} Hz):",
    agents_header="Road users nearby (at most {max_agents}, radius {radius} m):",
    agents_none="Nobody around within {radius} m.",
    goal_header="Destination:",
    goal_shape="Head for the point ({goal_x} m ahead, {goal_y} m left).",
    goal_time_between="Arrive after {time_min} s but before {time_max} s.",
    goal_speed_min="Keep at least {v_min} m/s when you get there.",
    command_header="How to drive:",
    answer_instruction=(
        "Reply only with JSON holding the next {horizon} seconds as {n_states} states spaced "
        '{dt} s apart:\n{"states": [{"t": {dt}, ...}]}'
    ),
)
#: What the prompt optimiser writes: a new intro and answer wording mapped onto the default.
OPTIMISED = template_from_instruction(
    "Act as a careful planner; the picture shows the {radius} m around you from above.\n\n"
    "Give {n_states} states ({dt} s steps) covering {horizon} s as one JSON object, nothing else.",
    DEFAULT_TEMPLATE,
    "bev",
)
TEMPLATES = {"default": DEFAULT_TEMPLATE, "reworded": REWORDED, "optimised": OPTIMISED}


def _row(horizon: float = 3.0) -> dict:
    r = make_row("sporty", v=7.256, a=0.5123, horizon_s=horizon)
    r["ego_history"][0][4] = None  # written as n/a
    r["agents"] = [
        {"id": 7, "type": "truck", "x": 12.5, "y": -3.25, "v": 4.0, "heading": 0.125,
         "length": 9.5, "width": 2.5},
        {"id": 9, "type": "pedestrian", "x": -4.0, "y": 6.5, "v": 1.25, "heading": -1.5,
         "length": 0.5, "width": 0.5},
    ]  # fmt: skip
    r["goal"] = {"kind": "shape", "x": 55.5, "y": -2.25, "time_min_s": 2.0, "time_max_s": 9.5,
                 "v_min": 3.0, "v_max": None}  # fmt: skip
    return r


COMMANDS = [c for table in (STYLE_COMMANDS, HELD_OUT_COMMANDS) for cs in table.values() for c in cs]


@pytest.mark.parametrize("name", sorted(TEMPLATES))
@pytest.mark.parametrize("view", ["bev", "fpv"])
@pytest.mark.parametrize("horizon", [3.0, 5.0])
def test_every_template_and_paraphrase_round_trips(name, view, horizon):
    template = TEMPLATES[name]
    row = _row(5.0)
    write = bev_prompt if view == "bev" else fpv_prompt
    hist = np.array([[np.nan if v is None else v for v in r] for r in row["ego_history"]])
    for command in COMMANDS:
        prompt = write(row, command, template, horizon=horizon)
        p = parse_prompt(human_turn(prompt), template)
        assert p.command == command
        assert p.horizon == horizon
        np.testing.assert_allclose(p.history, hist, atol=0.0051, equal_nan=True)
        assert p.goal == {"kind": "shape", "x": 55.5, "y": -2.25, "time_min": 2.0,
                          "time_max": 9.5, "v_min": 3.0}  # fmt: skip
        if view == "bev":
            assert [(a["id"], a["type"], a["x"], a["heading"]) for a in p.agents] == [
                ("7", "truck", 12.5, 0.125),
                ("9", "pedestrian", -4.0, -1.5),
            ]
        else:
            assert p.agents == []


def test_a_foreign_wording_still_gives_its_history_but_no_horizon():
    prompt = bev_prompt(_row(), "Drive.", REWORDED)
    p = parse_prompt(prompt)  # read with the default template
    assert p.history.shape == (6, 6) and p.horizon is None and p.agents == []


def test_a_placeholder_used_twice_must_repeat_its_value():
    rx = sentence_regex("every {dt} s from t = {dt} s")
    assert rx.search("every 0.5 s from t = 0.5 s").group("dt") == "0.5"
    assert rx.search("every 0.5 s from t = 1.0 s") is None


def test_the_image_token_is_the_writer_s():
    assert strip_image_token(human_turn("hello")) == "hello"
    assert split_human_turn(human_turn("hello")) == "hello"
    with pytest.raises(ValueError):
        split_human_turn("hello")
    with pytest.raises(ValueError):
        split_human_turn(human_turn("hello <image>"))
