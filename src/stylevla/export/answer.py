"""The model's answer (the ``gpt`` turn): one JSON object of future ego states (shared/DESIGN.md).

```json
{"states": [{"t": 0.5, "x": 4.12, "y": 0.03, "v": 8.31, "a": 0.42, "heading": 0.010}, ...]}
```
Design: numbers are written with a fixed number of decimals (t 1; x, y, v, a 2; heading 3), so
every answer has the same token pattern and ``answer_states`` (the rounded values the answer
holds, i.e. what the model is trained to output) is exactly what parsing the text gives back.
The layout is that of ``json.dumps(obj, separators=(", ", ": "))``, written by hand only because
``json`` cannot keep trailing zeros (``0.010``). ``parse_answer_strict`` accepts exactly this
form and nothing else; it is for round-trip tests, the tolerant evaluation parser lives in eval.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from stylevla.dataset.instance import FUTURE_DT, STATE_COLUMNS

#: Keys of one answer state, in order (``STATE_COLUMNS``: t, then the paper's eq. (1) state).
ANSWER_KEYS: tuple[str, ...] = STATE_COLUMNS
#: Decimals written per key.
DECIMALS: dict[str, int] = {"t": 1, "x": 2, "y": 2, "v": 2, "a": 2, "heading": 3}
_GRID_TOL = 1e-6


def format_number(value: float, decimals: int) -> str:
    """``value`` with exactly ``decimals`` decimals, ``0.00`` instead of ``-0.00``.

    Raises ``ValueError`` for NaN or infinity (JSON cannot hold them)."""
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"cannot write a non-finite number ({value}) into an answer")
    text = f"{value:.{decimals}f}"
    if text.startswith("-") and float(text) == 0.0:
        text = text[1:]
    return text


def _as_rows(future_rows: Any) -> np.ndarray:
    rows = np.asarray(future_rows, dtype=np.float64)
    if rows.ndim != 2 or rows.shape[1] != len(ANSWER_KEYS) or len(rows) == 0:
        raise ValueError(
            f"future rows must be a non-empty (T, 6) array of [t, x, y, v, a, heading], "
            f"got shape {rows.shape}"
        )
    return rows


def truncate_future(future_rows: Any, horizon: float | None = None) -> np.ndarray:
    """The (K, 6) rows with t ≤ ``horizon`` (all if ``None``), checked to lie on the 2 Hz grid
    t = 0.5, 1.0, ... without gaps; a future shorter than ``horizon`` is a ``ValueError``."""
    rows = _as_rows(future_rows)
    expected = np.arange(1, len(rows) + 1) * FUTURE_DT
    if not np.allclose(rows[:, 0], expected, atol=_GRID_TOL, rtol=0.0):
        raise ValueError(f"future times {rows[:, 0].tolist()} are not 0.5, 1.0, ... s")
    if horizon is None:
        return rows
    n = round(float(horizon) / FUTURE_DT)
    if n < 1 or abs(n * FUTURE_DT - float(horizon)) > _GRID_TOL:
        raise ValueError(f"horizon must be a positive multiple of {FUTURE_DT} s, got {horizon}")
    if n > len(rows):
        raise ValueError(
            f"the future covers {len(rows) * FUTURE_DT:.1f} s, shorter than the horizon "
            f"{float(horizon):.1f} s"
        )
    return rows[:n]


def _row_template() -> tuple[str, tuple[tuple[str, str], ...]]:
    """The format string of one answer state, and the (negative zero, zero) texts to mend."""
    fields, mend = [], []
    for i, k in enumerate(ANSWER_KEYS):
        d = DECIMALS[k]
        fields.append(f'"{k}": {{:.{d}f}}')
        end = "}" if i == len(ANSWER_KEYS) - 1 else ","
        zero = "0." + "0" * d if d else "0"
        mend.append((f'"{k}": -{zero}{end}', f'"{k}": {zero}{end}'))
    return "{{" + ", ".join(fields) + "}}", tuple(mend)


_ROW_TEMPLATE, _NEGATIVE_ZEROS = _row_template()


def format_answer(future_rows: Any) -> str:
    """The ``gpt`` turn for (T, 6) rows ``[t, x, y, v, a, heading]`` (e.g. a row's ``future``,
    truncated with ``truncate_future``): each number as ``format_number`` writes it (one format
    string per state, so a batch of answers is cheap)."""
    rows = _as_rows(future_rows)
    if not np.isfinite(rows).all():
        bad = rows[~np.isfinite(rows)][0]
        raise ValueError(f"cannot write a non-finite number ({bad}) into an answer")
    text = '{"states": [' + ", ".join(_ROW_TEMPLATE.format(*r) for r in rows.tolist()) + "]}"
    if "-0." in text:
        for negative, zero in _NEGATIVE_ZEROS:
            text = text.replace(negative, zero)
    return text


def format_states(states: Any) -> str:
    """The answer for (T, 5) states ``[x, y, v, a, heading]`` at t = 0.5, 1.0, … s (the times
    of an answer's states are implied by their order)."""
    states = np.asarray(states, dtype=np.float64)
    t = (np.arange(len(states)) + 1.0) * FUTURE_DT
    return format_answer(np.column_stack([t, states]))


def answer_states(row: Mapping[str, Any], horizon: float | None = None) -> np.ndarray:
    """(T, 5) ``[x, y, v, a, heading]`` exactly as the answer for ``row`` writes them (rounded):
    the regression target that matches the text the model is trained on."""
    rows = truncate_future(row["future"], horizon)
    return np.array(
        [
            [
                float(format_number(v, DECIMALS[k]))
                for k, v in zip(ANSWER_KEYS[1:], r[1:], strict=True)
            ]
            for r in rows
        ],
        dtype=np.float64,
    )


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def parse_answer_strict(text: str, with_time: bool = False) -> np.ndarray:
    """Parse an answer written by ``format_answer``: (T, 5) ``[x, y, v, a, heading]`` (or (T, 6)
    with t first if ``with_time``).

    Strict: the text must be exactly ``format_answer`` of its own values (keys, order, decimals,
    spacing, t = 0.5, 1.0, ...); anything else raises ``ValueError``."""
    try:
        obj = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValueError(f"answer is not JSON: {exc}") from None
    if not isinstance(obj, dict) or list(obj) != ["states"]:
        raise ValueError('answer must be a JSON object with the single key "states"')
    states = obj["states"]
    if not isinstance(states, list) or not states:
        raise ValueError('"states" must be a non-empty list')
    rows = []
    for i, state in enumerate(states):
        if not isinstance(state, dict) or tuple(state) != ANSWER_KEYS:
            raise ValueError(f"state {i} must have exactly the keys {', '.join(ANSWER_KEYS)}")
        if not all(_is_number(state[k]) for k in ANSWER_KEYS):
            raise ValueError(f"state {i}: every value must be a number")
        rows.append([float(state[k]) for k in ANSWER_KEYS])
    out = np.array(rows, dtype=np.float64)
    truncate_future(out)  # checks the time grid
    if format_answer(out) != text:
        raise ValueError("answer is not in the canonical form (decimals or spacing differ)")
    return out if with_time else out[:, 1:]
