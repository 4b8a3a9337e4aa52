"""Style commands, BEV/FPV prompts and prompt templates."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from stylevla.export.prompt_parse import parse_prompt
from stylevla.export.prompts import (
    DEFAULT_TEMPLATE,
    HELD_OUT_COMMANDS,
    IMAGE_TOKEN,
    ROUTE_TEMPLATE,
    STYLE_COMMANDS,
    PromptTemplate,
    bev_prompt,
    command_rng,
    fpv_prompt,
    has_route_section,
    human_turn,
    load_template,
    save_template,
    style_command,
    with_route_section,
)
from stylevla.styles import STYLES

from ..dataset.conftest import make_row

AGENT_LINE = "7, car, 10.00, 3.50, 5.00, 0.000, 4.50, 1.80"


def test_commands_cover_every_style_with_enough_paraphrases():
    assert set(STYLE_COMMANDS) == set(STYLES) == set(HELD_OUT_COMMANDS)
    for style in STYLES:
        assert len(STYLE_COMMANDS[style]) >= 6
        assert len(HELD_OUT_COMMANDS[style]) >= 3
        both = STYLE_COMMANDS[style] + HELD_OUT_COMMANDS[style]
        assert len(set(both)) == len(both), f"{style}: duplicate paraphrase"


def test_held_out_commands_are_disjoint_from_training_ones():
    train = {c.lower() for cs in STYLE_COMMANDS.values() for c in cs}
    held = {c.lower() for cs in HELD_OUT_COMMANDS.values() for c in cs}
    assert not train & held


@pytest.mark.parametrize("table", [STYLE_COMMANDS, HELD_OUT_COMMANDS])
def test_each_command_names_its_style_and_no_other(table):
    for style, commands in table.items():
        for command in commands:
            text = command.lower()
            assert style in text, command
            assert not [s for s in STYLES if s != style and s in text], command


def test_style_command_is_seeded_and_varies_across_seeds():
    a = [style_command("comfort", np.random.default_rng(3)) for _ in range(3)]
    assert len(set(a)) == 1
    seen = {style_command("comfort", np.random.default_rng(s)) for s in range(200)}
    assert seen == set(STYLE_COMMANDS["comfort"])
    held = {style_command("sporty", np.random.default_rng(s), held_out=True) for s in range(50)}
    assert held <= set(HELD_OUT_COMMANDS["sporty"])
    with pytest.raises(ValueError, match="unknown style"):
        style_command("reckless", np.random.default_rng(0))


def test_command_rng_depends_only_on_seed_and_instance_id():
    x = command_rng(0, "a__1__comfort__0000").integers(1 << 30, size=4)
    y = command_rng(0, "a__1__comfort__0000").integers(1 << 30, size=4)
    z = command_rng(1, "a__1__comfort__0000").integers(1 << 30, size=4)
    np.testing.assert_array_equal(x, y)
    assert not np.array_equal(x, z)


def test_bev_prompt_has_all_sections_in_the_ego_frame():
    row = make_row("comfort", v=8.0, horizon_s=3.0)
    text = bev_prompt(row, "Drive in Comfort mode.")
    for header in (
        "Ego Vehicle History",
        "Traffic Agents States",
        "Goal Region",
        "Style Command",
    ):
        assert header in text
    assert "t, x, y, v, a, heading" in text
    assert "-0.5, -4.00, 0.00, 8.00, 0.00, 0.000" in text
    assert "0.0, 0.00, 0.00, 8.00, 0.00, 0.000" in text
    assert "id, type, x, y, v, heading, length, width" in text
    assert AGENT_LINE in text
    assert "x = 50.00 m, y = 0.00 m" in text
    assert "Drive in Comfort mode." in text
    assert "x points forward" in text and "y to the left" in text
    assert '{"states": [{"t": 0.5, "x": ...' in text
    assert "6 future ego states" in text and "t = 3.0 s" in text
    assert text.index("Ego Vehicle History") < text.index("Traffic Agents States")
    assert text.index("Goal Region") < text.index("Style Command") < text.index("Answer")


def test_fpv_prompt_is_vision_only():
    row = make_row("safety")
    bev = bev_prompt(row, "Drive in Safety mode.")
    fpv = fpv_prompt(row, "Drive in Safety mode.")
    assert AGENT_LINE in bev
    assert "Traffic Agents" not in fpv and AGENT_LINE not in fpv
    assert "id, type" not in fpv
    for part in ("Ego Vehicle History", "Goal Region", "Drive in Safety mode.", '{"states"'):
        assert part in fpv
    assert "front roof camera" in fpv


def test_prompt_horizon_overrides_the_row_horizon():
    row = make_row("sporty", horizon_s=5.0)
    assert "t = 5.0 s" in bev_prompt(row, "c") and "10 future" in bev_prompt(row, "c")
    short = bev_prompt(row, "c", horizon=3.0)
    assert "t = 3.0 s" in short and "6 future" in short
    with pytest.raises(ValueError):
        bev_prompt(row, "c", horizon=0.0)


def test_agents_are_capped_at_ten_and_absence_is_said():
    row = make_row()
    agent = row["agents"][0]
    row["agents"] = [dict(agent, id=i) for i in range(12)]
    text = bev_prompt(row, "c")
    assert "\n9, car," in text and "\n10, car," not in text
    row["agents"] = []
    assert "No other traffic participants within 30 m." in bev_prompt(row, "c")


def test_goal_intervals_and_kinds_are_worded():
    row = make_row()
    row["goal"] = dict(row["goal"], time_min_s=1.5, time_max_s=6.0, v_min=5.0, v_max=10.0)
    text = bev_prompt(row, "c")
    assert "between 1.5 s and 6.0 s from now" in text
    assert "speed between 5.00 and 10.00 m/s" in text
    row["goal"] = dict(row["goal"], kind="route_end", time_min_s=-2.0, v_min=None)
    text = fpv_prompt(row, "c")
    assert "No goal position is given" in text
    assert "within 6.0 s from now" in text and "at most 10.00 m/s" in text


def test_negative_zero_is_written_as_zero():
    row = make_row()
    row["ego_history"][-1] = [0.0, -0.0001, -0.0, 8.0, -0.001, -0.0001]
    assert "0.0, 0.00, 0.00, 8.00, 0.00, 0.000" in bev_prompt(row, "c")


def test_human_turn_starts_with_the_image_token():
    assert human_turn("hello") == f"{IMAGE_TOKEN}\nhello"
    assert IMAGE_TOKEN == "<image>"


def test_template_round_trips_through_json_and_rewords_the_prompt(tmp_path):
    custom = PromptTemplate(command_header="Driving style requested:")
    path = save_template(tmp_path / "template.json", custom)
    assert load_template(path) == custom
    assert "Driving style requested:\nGo." in bev_prompt(make_row(), "Go.", custom)
    assert load_template(save_template(tmp_path / "d.json")) == DEFAULT_TEMPLATE


def test_template_file_may_omit_fields_but_not_invent_them(tmp_path):
    path = tmp_path / "t.json"
    path.write_text(json.dumps({"goal_header": "Target:"}), encoding="utf-8")
    assert load_template(path).goal_header == "Target:"
    assert load_template(path).history_header == DEFAULT_TEMPLATE.history_header
    path.write_text(json.dumps({"nonsense": "x"}), encoding="utf-8")
    with pytest.raises(ValueError, match="unknown template field"):
        load_template(path)


def test_template_rejects_unknown_placeholders():
    with pytest.raises(ValueError, match="placeholder"):
        PromptTemplate(goal_header="Goal at {goal_z}")
    custom = PromptTemplate(goal_header="Goal (within {radius} m):")
    assert "Goal (within 30 m):" in bev_prompt(make_row(), "c", custom)


def test_the_route_section_is_written_and_read_back_only_when_the_template_has_it():
    row = dict(make_row(), route=ROUTE)
    plain = bev_prompt(row, "c")
    assert "Route Ahead" not in plain and parse_prompt(plain).route is None
    text = bev_prompt(row, "c", ROUTE_TEMPLATE)
    assert "Route Ahead:\nTarget speed 13.89 m/s" in text
    assert text.index("Goal Region:") < text.index("Route Ahead:") < text.index("Style Command:")
    parsed = parse_prompt(text, ROUTE_TEMPLATE)
    assert parsed.route == {"speed": 13.89, "points": [(10.0, 0.1), (19.8, -1.5), (38.0, -7.25)]}
    assert parse_prompt(fpv_prompt(row, "c", ROUTE_TEMPLATE), ROUTE_TEMPLATE).route == parsed.route
    # a template with a route section refuses a row without a route, by name
    with pytest.raises(ValueError, match="no route"):
        bev_prompt(make_row(), "c", ROUTE_TEMPLATE)
    # --route on an optimised template adds the wording only where it has none
    custom = PromptTemplate(goal_header="Goal:")
    assert with_route_section(custom).goal_header == "Goal:"
    assert has_route_section(with_route_section(custom)) and not has_route_section(custom)
    assert with_route_section(ROUTE_TEMPLATE) is ROUTE_TEMPLATE


def _goal_variants():
    base = make_row()
    g = base["goal"]
    variants = [
        dict(g, time_min_s=1.0, time_max_s=4.0, v_min=2.0, v_max=9.0),
        dict(g, kind="lanelet", time_min_s=1.0, v_min=2.0),
        dict(g, kind="route_end", time_min_s=0.0, time_max_s=4.0, v_max=9.0),
    ]
    rows = []
    for i, goal in enumerate(variants):
        row = make_row()
        row["goal"] = goal
        if i == 0:
            row["agents"] = []
        rows.append(row)
    return rows


ROUTE = {"speed": 13.89, "points": [[10.0, 0.1], [19.8, -1.5], [38.0, -7.25]]}


def test_every_template_field_is_used_and_its_placeholders_filled():
    rows = [dict(r, route=ROUTE) for r in _goal_variants()]
    for field in ROUTE_TEMPLATE.to_dict():
        marked = dataclasses.replace(
            ROUTE_TEMPLATE, **{field: getattr(ROUTE_TEMPLATE, field) + " [{radius}]"}
        )
        texts = [f(r, "c", marked) for r in rows for f in (bev_prompt, fpv_prompt)]
        assert not any("{radius}" in t for t in texts), field
        assert any("[30]" in t for t in texts), f"template field {field} is never used"
