"""Tolerant parser of a model's answer into (T, 5) ``[x, y, v, a, heading]`` states.

Design: the canonical answer is ``{"states": [{"t": 0.5, "x": ..., "heading": ...}, ...]}``
(shared/DESIGN.md, ``stylevla.export.answer``). Models deviate, so the parser (1) scans the text
for balanced JSON-like spans (``{...}`` / ``[...]``, strings and escapes respected), in order, so
code fences and prose around the answer do not matter; (2) decodes each with ``json`` and, failing
that, with a small tokenising normaliser (single quotes, trailing commas, Python/JS literals,
unquoted keys, ``nan``/``inf``) — never ``eval``; (3) finds the states in the decoded value
(key aliases, wrappers, lists of objects, arrays of 5 or 6 columns, column dicts, numbers as
strings); (4) checks finiteness first (NaN, Infinity and magnitudes beyond ``MAX_ABS_VALUE``),
then the time grid and the horizon. The first span that holds states decides the outcome; every
failure is one of ``FAILURES`` and no input raises.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass
from typing import Any

import numpy as np

#: Failure classes of a model's answer, roughly in the order parsing gets stuck.
FAILURES: tuple[str, ...] = ("empty", "no_json", "wrong_schema", "wrong_length", "non_finite")
#: The label of a bug of this parser (it raised): never the model's fault, so it is not one of
#: ``FAILURES``, is reported on its own, and the tests fail on it.
PARSER_ERROR = "parser_error"

#: Keys that may hold the list of states.
CONTAINER_KEYS: tuple[str, ...] = ("states", "trajectory", "waypoints", "points", "future")
#: Accepted names of each field (first match wins), compared lower-case without units.
FIELD_ALIASES: dict[str, tuple[str, ...]] = {
    "t": ("t", "time"),
    "x": ("x", "pos_x"),
    "y": ("y", "pos_y"),
    "v": ("v", "speed", "velocity"),
    "a": ("a", "acc", "acceleration"),
    "heading": ("heading", "theta", "yaw", "psi", "orientation"),
}
_STATE_FIELDS = ("x", "y", "v", "a", "heading")

#: Limits that keep the worst case (adversarial text) cheap.
MAX_TEXT_CHARS = 100_000
#: At most this many spans are decoded, and this many characters go through the normaliser.
MAX_CANDIDATES = 64
_MAX_NORMALISED_CHARS = 300_000
_MAX_SCAN_STEPS = 2_000_000
_MAX_DEPTH = 6
#: Largest magnitude of a time or state value: beyond it (e.g. 1e308) squares and sums in the
#: metrics overflow, so such a value counts as ``non_finite`` like NaN and Infinity.
MAX_ABS_VALUE = 1e9
#: Tolerance (as a fraction of dt) for times to lie on the grid.
_GRID_TOL = 0.02


@dataclass(frozen=True)
class ParseResult:
    """Outcome of ``parse_answer``.

    ``ok``: states were found and pass the checks; ``states``: (T, 5) float64, read-only, or
    ``None``; ``failure``: one of ``FAILURES`` or ``None``; ``detail``: a human-readable reason
    (for a success, the deviations from the canonical form that were accepted, if any).
    """

    ok: bool
    states: np.ndarray | None
    failure: str | None
    detail: str


class _Fail(Exception):
    """A classified failure inside the extraction (never escapes ``parse_answer``)."""

    def __init__(self, failure: str, detail: str) -> None:
        super().__init__(detail)
        self.failure = failure
        self.detail = detail


def _failure(failure: str, detail: str) -> ParseResult:
    return ParseResult(False, None, failure, detail)


# ---------------------------------------------------------------------------------------------
# 1. finding JSON-like spans


_OPEN = {"{": "}", "[": "]"}
_SPECIAL = re.compile(r"[\[\]{}\"'\\]")


class _Spans:
    """Balanced ``{...}`` / ``[...]`` spans of a text, found by scanning from each bracket.

    A scan from ``start`` skips strings in double or single quotes (with backslash escapes) and
    jumps between special characters with a regex. Each scan also settles every bracket it meets
    outside a string: one that it closes again has that end, one still open when the scan ends
    (at the end of the text or at a mismatched bracket) has none, since a scan from there would
    see the same characters. So a text costs a few linear scans, not one per bracket."""

    def __init__(self, text: str) -> None:
        self.text = text
        self.ends: dict[int, int | None] = {}
        self.steps = 0

    def end(self, start: int) -> int | None:
        """Index one past the bracket closing ``text[start]``, or ``None`` if unbalanced."""
        if start in self.ends:
            return self.ends[start]
        text = self.text
        stack = [start]
        pos = start + 1
        quote = ""
        while True:
            self.steps += 1
            m = _SPECIAL.search(text, pos)
            if m is None:
                break
            c = m.group()
            pos = m.end()
            if quote:
                if c == "\\":
                    pos += 1
                elif c == quote:
                    quote = ""
            elif c in "\"'":
                quote = c
            elif c in _OPEN:
                stack.append(pos - 1)
            elif c in "}]":
                opened = stack[-1]
                if c != _OPEN[text[opened]]:
                    break
                stack.pop()
                self.ends[opened] = pos
                if not stack:
                    return pos
        for opened in stack:
            self.ends[opened] = None
        return None

    def __iter__(self):
        """Spans in order of their start; ``skip_to`` moves the scan on behind a used span."""
        self._next = 0
        text = self.text
        while self.steps < _MAX_SCAN_STEPS:
            starts = [p for p in (text.find("{", self._next), text.find("[", self._next)) if p >= 0]
            if not starts:
                return
            start = min(starts)
            self._next = start + 1
            end = self.end(start)
            if end is not None:
                yield start, end

    def skip_to(self, pos: int) -> None:
        self._next = max(self._next, pos)


# ---------------------------------------------------------------------------------------------
# 2. decoding

_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?")
_IDENT = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
_LITERALS = {
    "true": "true",
    "false": "false",
    "null": "null",
    "True": "true",
    "False": "false",
    "None": "null",
    "nan": "NaN",
    "NaN": "NaN",
    "inf": "Infinity",
    "Inf": "Infinity",
    "infinity": "Infinity",
    "Infinity": "Infinity",
}


def _read_string(s: str, i: int) -> tuple[str, int]:
    """The string literal starting at ``s[i]`` (a quote) as its value, and the index behind it."""
    quote = s[i]
    i += 1
    chars: list[str] = []
    n = len(s)
    while i < n:
        c = s[i]
        if c == "\\" and i + 1 < n:
            nxt = s[i + 1]
            if nxt == "'" or nxt == '"':
                chars.append(nxt)
                i += 2
                continue
            try:  # a JSON escape (\n, \t, \uXXXX ...)
                seq = s[i : i + 6] if nxt == "u" else s[i : i + 2]
                chars.append(json.loads(f'"{seq}"'))
                i += len(seq)
            except ValueError:
                chars.append(nxt)
                i += 2
            continue
        if c == quote:
            return "".join(chars), i + 1
        chars.append(c)
        i += 1
    raise ValueError("unterminated string")


def _normalise(s: str) -> str:
    """Rewrite Python-literal-ish / JS-ish text into strict JSON, or raise ``ValueError``.

    Handles single-quoted strings, trailing commas, ``True/False/None``, ``nan/inf``, unquoted
    keys and numbers such as ``+1``, ``.5``, ``5.``. Any other character is an error."""
    out: list[str] = []
    i = 0
    n = len(s)
    while i < n:
        c = s[i]
        if c in " \t\r\n":
            i += 1
        elif c in "{}[]:":
            if c in "}]" and out and out[-1] == ",":
                out.pop()  # trailing comma
            out.append(c)
            i += 1
        elif c == ",":
            out.append(c)
            i += 1
        elif c in "\"'":
            value, i = _read_string(s, i)
            out.append(json.dumps(value))
        elif c in "+-.0123456789":
            m = _NUMBER.match(s, i)
            if m is None:
                sign = c
                ident = _IDENT.match(s, i + 1)
                if sign in "+-" and ident and _LITERALS.get(ident.group()) == "Infinity":
                    out.append("-Infinity" if sign == "-" else "Infinity")
                    i = ident.end()
                    continue
                if sign in "+-" and ident and _LITERALS.get(ident.group()) == "NaN":
                    out.append("NaN")
                    i = ident.end()
                    continue
                raise ValueError(f"unexpected {c!r} at {i}")
            number = float(m.group())
            if math.isinf(number):
                out.append("Infinity" if number > 0 else "-Infinity")
            else:
                out.append(repr(number))
            i = m.end()
        else:
            m = _IDENT.match(s, i)
            if m is None:
                raise ValueError(f"unexpected {c!r} at {i}")
            word = m.group()
            j = m.end()
            while j < n and s[j] in " \t\r\n":
                j += 1
            if j < n and s[j] == ":":
                out.append(json.dumps(word))  # unquoted key
            elif word in _LITERALS:
                out.append(_LITERALS[word])
            else:
                raise ValueError(f"unexpected word {word!r}")
            i = m.end()
    return " ".join(out)  # spaces keep adjacent tokens apart (``[1 2]`` stays invalid)


def _decode(span: str, budget: dict[str, int]) -> tuple[Any, bool] | None:
    """The value of a JSON-like span and whether it needed normalising, or ``None``.

    ``budget["normalised"]``: characters the (pure Python) normaliser may still read."""
    try:
        return json.loads(span), False
    except (ValueError, RecursionError):
        pass
    if len(span) > budget["normalised"]:
        return None
    budget["normalised"] -= len(span)
    try:
        return json.loads(_normalise(span)), True
    except (ValueError, RecursionError, OverflowError):
        return None


# ---------------------------------------------------------------------------------------------
# 3. finding states in a decoded value

_UNIT = re.compile(r"\s*[\(\[][^\)\]]*[\)\]]\s*$")
_NUMERIC_STRING = re.compile(
    r"\s*([+-]?(?:(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?|nan|inf|infinity))\s*"
    r"(?:m|s|rad|deg|m/s|mps|m/s\^?2|m/s²|m/s2)?\s*",
    re.IGNORECASE,
)


def _norm_key(key: str) -> str:
    return _UNIT.sub("", key).strip().lower()


def _number(value: Any) -> float:
    """A number, or a string holding one (optionally with a unit); ``_Fail`` otherwise."""
    if isinstance(value, bool) or value is None:
        raise _Fail("wrong_schema", f"{value!r} is not a number")
    if isinstance(value, int | float):
        try:
            return float(value)
        except OverflowError:
            return math.inf if value > 0 else -math.inf
    if isinstance(value, str):
        m = _NUMERIC_STRING.fullmatch(value)
        if m:
            return float(m.group(1))
    raise _Fail("wrong_schema", f"{str(value)[:40]!r} is not a number")


def _field(obj: dict[str, Any], field: str) -> Any:
    """The value of ``field`` in a state object under any of its aliases (``KeyError`` if none)."""
    keys = {}
    for k in obj:
        if isinstance(k, str):
            keys.setdefault(_norm_key(k), k)
    for alias in FIELD_ALIASES[field]:
        if alias in keys:
            return obj[keys[alias]]
    raise KeyError(field)


def _has_state_fields(obj: dict[str, Any]) -> bool:
    try:
        for f in ("x", "y"):
            _field(obj, f)
    except KeyError:
        return False
    return True


def _rows_from_objects(items: list[Any]) -> tuple[np.ndarray, bool]:
    rows = []
    with_time = all(isinstance(it, dict) and _has_time(it) for it in items)
    for i, it in enumerate(items):
        if not isinstance(it, dict):
            raise _Fail("wrong_schema", f"state {i} is not an object")
        try:
            row = [_number(_field(it, f)) for f in _STATE_FIELDS]
            if with_time:
                row.insert(0, _number(_field(it, "t")))
        except KeyError as exc:
            raise _Fail("wrong_schema", f"state {i} has no {exc.args[0]!r}") from None
        rows.append(row)
    return np.array(rows, dtype=np.float64), with_time


def _has_time(obj: dict[str, Any]) -> bool:
    try:
        _field(obj, "t")
    except KeyError:
        return False
    return True


def _rows_from_arrays(items: list[Any]) -> tuple[np.ndarray, bool]:
    widths = {len(it) for it in items}
    if len(widths) != 1 or widths.pop() not in (5, 6):
        raise _Fail(
            "wrong_schema", "rows must all have 5 ([x,y,v,a,h]) or 6 ([t,x,y,v,a,h]) values"
        )
    rows = [[_number(v) for v in it] for it in items]
    return np.array(rows, dtype=np.float64), len(items[0]) == 6


def _rows_from_columns(obj: dict[str, Any]) -> tuple[np.ndarray, bool]:
    try:
        cols = [_field(obj, f) for f in _STATE_FIELDS]
    except KeyError as exc:
        raise _Fail("wrong_schema", f"no {exc.args[0]!r} column") from None
    with_time = _has_time(obj)
    if with_time:
        cols.insert(0, _field(obj, "t"))
    if not all(isinstance(c, list) for c in cols) or len({len(c) for c in cols}) != 1:
        raise _Fail("wrong_schema", "columns must be lists of equal length")
    rows = [[_number(v) for v in row] for row in zip(*cols, strict=True)]
    return np.array(rows, dtype=np.float64).reshape(len(cols[0]), len(cols)), with_time


def _find_states(value: Any, depth: int = 0) -> tuple[np.ndarray, bool]:
    """(K, 5) or (K, 6) rows (the flag says t is the first column), or ``_Fail``."""
    if depth > _MAX_DEPTH:
        raise _Fail("wrong_schema", "nested too deeply")
    if isinstance(value, list):
        if not value:
            raise _Fail("wrong_length", "the list of states is empty")
        if all(isinstance(it, dict) for it in value):
            if all(_has_state_fields(it) for it in value):
                return _rows_from_objects(value)
            if len(value) == 1:
                return _find_states(value[0], depth + 1)
            return _rows_from_objects(value)  # raises the precise schema error
        if all(isinstance(it, list) for it in value):
            return _rows_from_arrays(value)
        raise _Fail("wrong_schema", "a list that is neither states nor rows of numbers")
    if isinstance(value, dict):
        keys = {_norm_key(k): k for k in value if isinstance(k, str)}
        for name in CONTAINER_KEYS:
            if name in keys:
                return _find_states(value[keys[name]], depth + 1)
        if _has_state_fields(value) and isinstance(_field(value, "x"), list):
            return _rows_from_columns(value)
        deeper: _Fail | None = None
        for child in value.values():  # a wrapper such as {"answer": {...}}: first child that fits
            if isinstance(child, dict | list) and child:
                try:
                    return _find_states(child, depth + 1)
                except _Fail as fail:
                    if fail.failure != "wrong_schema" and deeper is None:
                        deeper = fail  # e.g. {"answer": {"states": []}}
        if deeper is not None:
            raise deeper
        raise _Fail("wrong_schema", f"no states in an object with keys {list(value)[:8]}")
    raise _Fail("wrong_schema", f"a JSON {type(value).__name__} is not a trajectory")


# ---------------------------------------------------------------------------------------------
# 4. checks


def _check_finite(values: np.ndarray, what: str) -> None:
    """``_Fail("non_finite")`` if a value is NaN, infinite or beyond ``MAX_ABS_VALUE``."""
    with np.errstate(invalid="ignore"):
        bad = ~np.isfinite(values) | (np.abs(values) > MAX_ABS_VALUE)
    if np.any(bad):
        raise _Fail("non_finite", f"{what} is NaN, infinite or beyond ±{MAX_ABS_VALUE:g}")


def _check(
    rows: np.ndarray, with_time: bool, horizon_s: float | None, dt: float
) -> tuple[np.ndarray, list[str]]:
    """(T, 5) states after the finiteness, time-grid and horizon checks, and notes; or ``_Fail``.

    Finiteness comes first (of the times, then of the states the horizon keeps), so an answer
    holding NaN is ``non_finite`` whatever its length; a non-finite state behind the horizon of
    an answer with times is cut away, not counted."""
    notes: list[str] = []
    if len(rows) == 0:
        raise _Fail("wrong_length", "no states")
    n_needed = None
    if horizon_s is not None:
        n_needed = round(horizon_s / dt)
    if with_time:
        t = rows[:, 0]
        _check_finite(t, "a time")
        order = np.argsort(t, kind="stable")
        if np.any(order != np.arange(len(t))):
            notes.append("sorted by t")
        rows = rows[order]
        t = rows[:, 0]
        if abs(t[0]) <= _GRID_TOL * dt:  # the current state at t = 0 is not a prediction
            rows, t = rows[1:], t[1:]
            notes.append("dropped the t = 0 state")
        _check_finite(rows[:n_needed, 1:], "a state value")
        k = np.arange(1, len(t) + 1) * dt
        if len(t) == 0 or not np.allclose(t, k, rtol=0.0, atol=_GRID_TOL * dt):
            raise _Fail(
                "wrong_length",
                f"times {np.round(t[:12], 3).tolist()} are not {dt:g}, {2 * dt:g}, ... s",
            )
        if n_needed is not None and len(rows) > n_needed:
            rows = rows[:n_needed]
            notes.append(f"truncated to the {horizon_s:g} s horizon")
        rows = rows[:, 1:]
    else:
        _check_finite(rows, "a state value")
    if n_needed is not None and len(rows) != n_needed:
        raise _Fail(
            "wrong_length", f"{len(rows)} states, the {horizon_s:g} s horizon needs {n_needed}"
        )
    if len(rows) == 0:
        raise _Fail("wrong_length", "no states")
    return rows, notes


def parse_answer(text: str, horizon_s: float | None = None, dt: float = 0.5) -> ParseResult:
    """Parse a model's answer; never raises.

    Bad ``horizon_s`` / ``dt`` (a caller's bug) raise ``ValueError``; the text never makes it
    raise. With ``horizon_s``, exactly ``round(horizon_s / dt)`` states are required: with times given,
    they must lie on the grid dt, 2dt, ... (sorted first; a leading t = 0 state is dropped), and
    a longer answer is truncated to the horizon; without times, the count must match exactly.
    """
    if not (dt > 0 and math.isfinite(dt)):
        raise ValueError(f"dt must be a positive number, got {dt}")
    if horizon_s is not None and not (horizon_s >= dt / 2 and math.isfinite(horizon_s)):
        raise ValueError(f"horizon_s must be a positive multiple of dt, got {horizon_s}")
    try:
        return _parse(text, horizon_s, dt)
    except Exception as exc:  # a bug must not stop an evaluation run, nor pass as the model's
        return _failure(PARSER_ERROR, f"parser error: {type(exc).__name__}: {exc}"[:200])


def _parse(text: Any, horizon_s: float | None, dt: float) -> ParseResult:
    if isinstance(text, bytes | bytearray):
        text = text.decode("utf-8", errors="replace")
    if not isinstance(text, str) or not text.strip():
        return _failure("empty", "the answer is empty")
    notes = []
    if len(text) > MAX_TEXT_CHARS:
        text = text[:MAX_TEXT_CHARS]
        notes.append(f"text cut to {MAX_TEXT_CHARS} characters")
    if "```" in text:
        notes.append("code fence")
    first_schema_error: _Fail | None = None
    decoded_any = False
    spans = _Spans(text)
    budget = {"normalised": _MAX_NORMALISED_CHARS}
    for tried, (start, end) in enumerate(spans):
        if tried >= MAX_CANDIDATES:
            break
        span = text[start:end]
        got = _decode(span, budget)
        if got is None:
            continue  # look inside it
        decoded_any = True
        spans.skip_to(end)  # its inside is searched in the decoded value
        value, normalised = got
        try:
            rows, with_time = _find_states(value)
        except _Fail as fail:
            if fail.failure != "wrong_schema":
                return _failure(fail.failure, fail.detail)
            first_schema_error = first_schema_error or fail
            continue
        try:
            states, check_notes = _check(rows, with_time, horizon_s, dt)
        except _Fail as fail:
            return _failure(fail.failure, fail.detail)
        if normalised:
            notes.append("normalised (quotes, commas or literals)")
        if text.strip() != span:
            notes.append("text around the JSON")
        states = np.ascontiguousarray(states, dtype=np.float64)
        states.setflags(write=False)
        return ParseResult(True, states, None, "; ".join(notes + check_notes))
    if first_schema_error is not None:
        return _failure("wrong_schema", first_schema_error.detail)
    if decoded_any:
        return _failure("wrong_schema", "JSON found but no states")
    return _failure("no_json", "no JSON object or array in the answer")
