"""The tolerant answer parser: every accepted deviation, every failure class, and fuzzing."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from stylevla.eval.parse import FAILURES, ParseResult, parse_answer
from stylevla.export.answer import format_answer

ROWS = [[0.5 * (k + 1), 4.0 * (k + 1), 0.1 * k, 8.0 + k, 0.2, -0.01 * k] for k in range(6)]
STATES = np.array(ROWS)[:, 1:]
CANONICAL = format_answer(ROWS)


def _ok(text: str, horizon_s: float | None = 3.0, expected=STATES) -> ParseResult:
    r = parse_answer(text, horizon_s)
    assert r.ok, (r.failure, r.detail)
    assert r.failure is None
    np.testing.assert_allclose(r.states, expected, atol=1e-9)
    return r


def _fails(text: str, failure: str, horizon_s: float | None = 3.0) -> ParseResult:
    r = parse_answer(text, horizon_s)
    assert not r.ok and r.states is None
    assert r.failure == failure, (r.failure, r.detail)
    assert r.detail
    return r


def _objects(keys=("t", "x", "y", "v", "a", "heading"), rows=ROWS) -> list[dict]:
    return [dict(zip(keys, r, strict=True)) for r in rows]


# --- accepted forms ---------------------------------------------------------------------------


def test_canonical_answer():
    r = _ok(CANONICAL)
    assert r.detail == ""
    assert r.states.dtype == np.float64 and r.states.shape == (6, 5)
    assert not r.states.flags.writeable


def test_without_horizon_all_states():
    _ok(CANONICAL, None)


def test_markdown_code_fence():
    r = _ok(f"```json\n{CANONICAL}\n```")
    assert "code fence" in r.detail
    _ok(f"```\n{json.dumps(json.loads(CANONICAL), indent=2)}\n```")


def test_prose_before_and_after_with_brackets_and_apostrophes():
    _ok(f"Here's the plan [sporty mode] {{not json}}:\n{CANONICAL}\nThat's it (see [1]).")


def test_first_json_with_states_wins():
    other = format_answer([[r[0], *(v + 100 for v in r[1:])] for r in ROWS])
    _ok(f'{{"note": 1}} then {CANONICAL} and {other}')


def test_array_of_arrays_5_and_6_columns():
    _ok(json.dumps(STATES.tolist()))
    _ok(json.dumps(ROWS))
    _ok(json.dumps({"states": STATES.tolist()}))


def test_top_level_list_of_state_objects():
    _ok(json.dumps(_objects()))


@pytest.mark.parametrize(
    "container", ["states", "trajectory", "waypoints", "points", "future", "Trajectory"]
)
def test_container_keys(container):
    _ok(json.dumps({container: _objects()}))


@pytest.mark.parametrize(
    "keys",
    [
        ("time", "pos_x", "pos_y", "speed", "acc", "theta"),
        ("t", "x", "y", "velocity", "acceleration", "yaw"),
        ("T", "X", "Y", "V", "A", "psi"),
        ("t (s)", "x (m)", "y (m)", "v (m/s)", "a (m/s^2)", "orientation"),
    ],
)
def test_key_aliases(keys):
    _ok(json.dumps({"states": _objects(keys)}))


def test_without_time_keys():
    _ok(json.dumps({"states": _objects(("x", "y", "v", "a", "heading"), STATES.tolist())}))


def test_numbers_as_strings_with_units():
    objs = [{k: f"{v}" for k, v in o.items()} for o in _objects()]
    objs[0]["v"] = f"{objs[0]['v']} m/s"
    objs[1]["t"] = "1.0s"
    _ok(json.dumps({"states": objs}))


def test_single_quotes_trailing_commas_python_literals():
    py = str({"states": _objects()})  # Python repr: single quotes
    r = _ok(py)
    assert "normalised" in r.detail
    _ok(py.replace("}]", "},]").replace("}, {", ", }, {"))
    _ok(
        "{states: ["
        + ", ".join("{" + ", ".join(f"{k}: {v!r}" for k, v in o.items()) + "}" for o in _objects())
        + ",],}"
    )
    _ok("{'states': " + str(STATES.tolist()) + ", 'done': True, 'note': None, 'q': 'it\\'s'}")


def test_numbers_in_odd_but_readable_notation():
    _ok("{'states': [[+1, .5, 5., 0, 0]]}", None, np.array([[1.0, 0.5, 5.0, 0, 0]]))


def test_wrapped_answer():
    _ok(json.dumps({"answer": {"states": _objects()}}))
    _ok(json.dumps({"reasoning": "keep lane", "meta": [1, 2], "result": {"states": _objects()}}))
    _ok(json.dumps([{"states": _objects()}]))


def test_column_dict():
    cols = {k: [r[i] for r in ROWS] for i, k in enumerate(("t", "x", "y", "v", "a", "heading"))}
    _ok(json.dumps(cols))
    _ok(json.dumps({"trajectory": cols}))


def test_unsorted_times_are_sorted():
    objs = _objects()[::-1]
    assert "sorted" in _ok(json.dumps({"states": objs})).detail


def test_current_state_at_t0_is_dropped():
    rows = [[0.0, 0.0, 0.0, 8.0, 0.2, 0.0], *ROWS]
    assert "t = 0" in _ok(json.dumps(rows)).detail


def test_longer_answer_with_times_is_truncated_to_the_horizon():
    r = _ok(CANONICAL, 2.0, STATES[:4])
    assert "truncated" in r.detail
    _ok(CANONICAL, 0.5, STATES[:1])


def test_other_dt():
    rows = [[1.0 * (k + 1), *r[1:]] for k, r in enumerate(ROWS)]
    r = parse_answer(json.dumps(rows), 6.0, dt=1.0)
    assert r.ok and r.states.shape == (6, 5)


# --- failures ---------------------------------------------------------------------------------


@pytest.mark.parametrize("text", ["", "   \n\t", None, b""])
def test_empty(text):
    _fails(text, "empty")


@pytest.mark.parametrize(
    "text",
    [
        "I cannot plan this.",
        "x=1, y=2",
        "1",
        '"states"',
        "{unclosed",
        "[1, 2",
        "{'a': }",
        "{states: [1 2]}",
        "}{",
    ],
)
def test_no_json(text):
    _fails(text, "no_json")


@pytest.mark.parametrize(
    "obj",
    [
        [1, 2, 3],
        {"foo": [1, 2]},
        {"states": [[1, 2, 3]]},
        {"states": [[1, 2, 3, 4, 5], [1, 2, 3, 4]]},
        {"states": [{"x": 1, "y": 2, "v": 3, "a": 4}]},
        {"states": [{"x": 1, "y": 2, "v": 3, "a": 4, "heading": "left"}]},
        {"states": [{"x": 1, "y": 2, "v": 3, "a": 4, "heading": True}]},
        {"states": [{"x": 1, "y": 2, "v": 3, "a": 4, "heading": None}]},
        {"states": [[1, 2, 3, 4, 5], {"x": 1}]},
        {"states": "[[1,2,3,4,5]]"},
    ],
)
def test_wrong_schema(obj):
    _fails(json.dumps(obj), "wrong_schema", None)


def test_wrong_length():
    _fails(json.dumps({"states": []}), "wrong_length")
    _fails(CANONICAL, "wrong_length", 5.0)  # too short
    _fails(json.dumps(STATES.tolist()), "wrong_length", 2.0)  # too long, no times to truncate by
    _fails(json.dumps(STATES[:5].tolist()), "wrong_length", 3.0)
    gap = [r for r in ROWS if r[0] != 1.5]
    _fails(json.dumps(gap), "wrong_length", None)  # a missing step
    _fails(json.dumps([ROWS[0], *ROWS]), "wrong_length", None)  # a duplicate time
    off = [[r[0] + 0.2, *r[1:]] for r in ROWS]
    _fails(json.dumps(off), "wrong_length", None)  # off the 0.5 s grid
    one_hz = [[1.0 * (k + 1), *r[1:]] for k, r in enumerate(ROWS)]
    _fails(json.dumps(one_hz), "wrong_length", 6.0)


@pytest.mark.parametrize("bad", ["NaN", "Infinity", "-Infinity", "1e999", '"nan"', "nan", "inf"])
def test_non_finite(bad):
    _fails('{"states": [[1, 2, 3, 4, ' + bad + "]]}", "non_finite", None)


@pytest.mark.parametrize("bad", ["NaN", "Infinity", "-Infinity", "1e308", "-1e308", "1e999"])
@pytest.mark.parametrize("with_time", [True, False])
def test_one_state_answer_with_a_non_finite_value_is_non_finite(bad, with_time):
    """Finiteness is checked before the length: a one-state answer holding NaN, Infinity or a
    value whose square overflows is ``non_finite``, not ``wrong_length``."""
    row = "[1, 2, 3, 4, " + bad + "]"
    if with_time:
        row = "[0.5, 1, 2, 3, 4, " + bad + "]"
    r = _fails('{"states": [' + row + "]}", "non_finite", 3.0)
    assert "finite" in r.detail
    obj = '{"states": [{"t": 0.5, "x": ' + bad + ', "y": 0, "v": 1, "a": 0, "heading": 0}]}'
    _fails(obj, "non_finite", 3.0)


def test_a_huge_time_is_non_finite():
    _fails("[[1e308, 1, 2, 3, 4, 5]]", "non_finite", None)


def test_non_finite_time():
    _fails("[[NaN, 1, 2, 3, 4, 5]]", "non_finite", None)


def test_non_finite_beyond_the_horizon_is_truncated_away():
    rows = [*ROWS, [3.5, math.nan, 0, 0, 0, 0]]
    text = json.dumps({"states": _objects(rows=rows)})
    _ok(text, 3.0)
    _fails(text, "non_finite", None)


def test_bad_horizon_is_a_caller_error():
    with pytest.raises(ValueError):
        parse_answer(CANONICAL, 0.0)
    with pytest.raises(ValueError):
        parse_answer(CANONICAL, 3.0, dt=0.0)


def test_adversarial_text_is_cheap():
    import time

    for text in [
        "[" * 100_000,
        "{'" * 50_000,
        "[1," * 60_000,
        "'" + "[" * 100_000,
        "{" * 1000 + CANONICAL,
    ]:
        t0 = time.perf_counter()
        r = parse_answer(text, 3.0)
        assert time.perf_counter() - t0 < 2.0
        assert r.failure in FAILURES or r.ok  # never PARSER_ERROR


# --- fuzzing: no input raises, and the result is always coherent ------------------------------


def _coherent(r: ParseResult, horizon_s: float | None) -> None:
    assert isinstance(r, ParseResult)
    if r.ok:
        assert r.failure is None and r.states is not None
        assert r.states.ndim == 2 and r.states.shape[1] == 5 and len(r.states) >= 1
        assert np.all(np.isfinite(r.states))
        if horizon_s is not None:
            assert len(r.states) == round(horizon_s / 0.5)
    else:  # a parser bug (PARSER_ERROR) is not in FAILURES: the fuzz tests fail on it
        assert r.states is None and r.failure in FAILURES and isinstance(r.detail, str)


_horizons = st.sampled_from([None, 0.5, 3.0, 5.0])
_FUZZ = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@_FUZZ
@given(st.text(), _horizons)
def test_fuzz_arbitrary_text(text, horizon_s):
    _coherent(parse_answer(text, horizon_s), horizon_s)


@_FUZZ
@given(st.text(alphabet="{}[]\"':,. 0123456789-+eEtxyvaheadingnstruNIf\\"), _horizons)
def test_fuzz_json_alphabet(text, horizon_s):
    _coherent(parse_answer(text, horizon_s), horizon_s)


_keys = st.sampled_from(
    ["t", "x", "y", "v", "a", "heading", "states", "trajectory", "speed", "yaw", "time", "answer"]
) | st.text(max_size=6)
_leaf = (
    st.none()
    | st.booleans()
    | st.integers(-(10**30), 10**30)
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=8)
    | st.sampled_from(["1.5", "nan", "2 m/s", "inf"])
)
_json = st.recursive(
    _leaf, lambda c: st.lists(c, max_size=7) | st.dictionaries(_keys, c, max_size=7), max_leaves=60
)


@_FUZZ
@given(_json, _horizons, st.sampled_from(["json", "python", "fenced"]))
def test_fuzz_arbitrary_json_values(value, horizon_s, style):
    text = {
        "json": json.dumps(value),
        "python": str(value),
        "fenced": f"```json\n{json.dumps(value)}\n```",
    }[style]
    _coherent(parse_answer(text, horizon_s), horizon_s)


@st.composite
def _mutated(draw):
    text = draw(st.sampled_from([CANONICAL, json.dumps(ROWS), str({"states": _objects()})]))
    chars = list(text)
    for _ in range(draw(st.integers(1, 6))):
        op = draw(st.sampled_from(["delete", "insert", "replace", "cut"]))
        i = draw(st.integers(0, max(len(chars) - 1, 0)))
        c = draw(st.sampled_from(list("{}[]\"':,.-0123456789eN ")))
        if op == "delete" and chars:
            del chars[i]
        elif op == "insert":
            chars.insert(i, c)
        elif op == "replace" and chars:
            chars[i] = c
        elif op == "cut":
            chars = chars[:i]
    return "".join(chars)


@_FUZZ
@given(_mutated(), _horizons)
def test_fuzz_mutated_valid_answers(text, horizon_s):
    _coherent(parse_answer(text, horizon_s), horizon_s)


def test_wrapped_empty_states_is_wrong_length():
    _fails(json.dumps({"answer": {"states": []}}), "wrong_length")
    _ok(json.dumps({"notes": [], "answer": {"states": _objects()}}))
