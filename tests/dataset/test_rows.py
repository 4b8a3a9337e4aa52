"""Planning-instance rows: the ego frame's heading convention is the project's one."""

from __future__ import annotations

import math

import numpy as np

from stylevla.dataset.rows import ego_frame
from stylevla.export.prompts import bev_prompt
from stylevla.scenarios.load import EgoState

from .conftest import make_row


def test_headings_in_rows_and_prompts_are_wrapped_to_minus_pi_exclusive():
    state = EgoState(time_step=0, x=0.0, y=0.0, heading=math.pi / 2, v=5.0, a=0.0)
    _, heading = ego_frame(state)
    back = heading(np.array([-math.pi / 2, math.pi / 2 + math.pi]))  # −π relative, both ways
    np.testing.assert_allclose(back, [math.pi, math.pi])
    row = make_row("default")
    row["ego_history"][-2][5] = float(back[0])
    prompt = bev_prompt(row, "Drive.")
    assert "3.142" in prompt and "-3.142" not in prompt
