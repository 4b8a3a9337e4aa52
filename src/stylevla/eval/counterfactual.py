"""Counterfactual queries: the same state asked again with another style's command.

Design (shared/DESIGN.md "Style: factual and counterfactual"): every evaluation sample is one
state of style k's rollout and carries every style's planner choice from that very state
(``meta.style_futures``). The *factual* query is the sample itself (command k, scored against
k's future). A *counterfactual* query keeps the frame, history, agents and goal and changes only
the Style Command to style j's, scored against j's future. Only these can show that a model
follows the words: the history already carries style k, so a model that reads it and ignores the
command scores well factually and zero on command response (``command_response``).

- **Which states** (``MODES``): ``none``; ``distinct`` (default) — states where at least two
  styles' futures differ by ``DISTINCT_ADE_M`` or more (ADE on x, y): elsewhere the command makes
  no difference to the target and no metric can tell who followed it; ``all``. ``limit`` caps the
  number of states (for paid endpoints): the states with the smallest sha256 of their id, so the
  pick is spread over scenarios, independent of file order and stable across reruns.
- **The wording**: the command is drawn from style j's paraphrase pool of the same kind as the
  factual command's (training pool, or the held-out pool of ``export --held-out-commands``), with
  ``prompts.counterfactual_command`` (seeded with the query id) — the export's counterfactual
  training samples use the same function, so a rerun asks byte-identical prompts. The factual command must occur exactly once in the prompt; it is
  replaced there and nowhere else, whatever the template's wording.
- **Ids**: ``query_id(sample_id, style)`` = ``{sample_id}@{style}`` (``export.prompts``, shared
  with the export's counterfactual training samples); the factual query keeps the
  sample id. Both go into the same resumable ``predictions.jsonl`` (``eval.run``), so a killed run
  re-asks nothing it has answered; ``eval.evaluate`` recomputes the expected query set from the
  run's recorded mode, limit and seed and counts a missing line as a failure.
- A counterfactual ``EvalSample``'s ``answer`` is style j's future as answer text and its meta has
  ``style`` = j (the requested style), ``state_style`` = k (whose rollout produced the state),
  ``command`` = the new wording, ``counterfactual`` = True and ``factual_id``.
"""

from __future__ import annotations

import dataclasses
import hashlib
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from stylevla.dataset.ambiguity import AMBIGUITY_ADE_M
from stylevla.eval.samples import EvalSample
from stylevla.export.answer import format_states
from stylevla.export.prompts import (
    HELD_OUT_COMMANDS,
    QUERY_SEP,
    counterfactual_command,
    with_command,
)
from stylevla.export.prompts import counterfactual_id as query_id
from stylevla.styles import STYLES

__all__ = ["QUERY_SEP", "query_id", "with_command"]

#: Which states get counterfactual queries (``--counterfactual``).
MODES: tuple[str, ...] = ("none", "distinct", "all")
DEFAULT_MODE = "distinct"
#: A state is "distinct" when two styles' futures from it differ by at least this ADE (m): the
#: dataset's ambiguity tolerance (``dataset.ambiguity``), one number for both.
DISTINCT_ADE_M = AMBIGUITY_ADE_M


def split_query_id(qid: str) -> tuple[str, str | None]:
    """``(sample_id, requested style)`` of a counterfactual query id, ``(qid, None)`` otherwise."""
    base, sep, style = qid.rpartition(QUERY_SEP)
    if sep and base and style in STYLES:
        return base, style
    return qid, None


def check_mode(mode: str) -> str:
    """``mode`` if it is one of ``MODES``, else a ``ValueError`` that lists them."""
    if mode not in MODES:
        raise ValueError(f"counterfactual mode must be one of {', '.join(MODES)}, got {mode!r}")
    return mode


def state_style(meta: Mapping[str, Any]) -> str:
    """The style whose rollout produced the sample's state (``state_style``, else ``style``)."""
    return str(meta.get("state_style") or meta.get("style"))


def style_futures(meta: Mapping[str, Any], steps: int | None = None) -> dict[str, np.ndarray]:
    """Every style's future from the sample's state as (T, 5) arrays, ``STYLES`` order; styles
    with no future (or another number of steps than ``steps``) are left out."""
    out: dict[str, np.ndarray] = {}
    futures = meta.get("style_futures") or {}
    for style in STYLES:
        fut = futures.get(style)
        if fut is None:
            continue
        arr = np.asarray(fut, dtype=np.float64)
        if arr.ndim != 2 or arr.shape[1] != 5 or (steps is not None and len(arr) != steps):
            continue
        out[style] = arr
    return out


def pairwise_ade(futures: np.ndarray) -> np.ndarray:
    """(..., K, K) ADE on (x, y) between every two of (..., K, T, 5) futures (NaN rows → NaN)."""
    d = futures[..., :, None, :, :2] - futures[..., None, :, :, :2]
    return np.sqrt((d * d).sum(axis=-1)).mean(axis=-1)


def is_distinct(meta: Mapping[str, Any], tol: float = DISTINCT_ADE_M) -> bool:
    """Whether at least two styles' futures from this state differ by ``tol`` m ADE or more."""
    futures = style_futures(meta)
    if len(futures) < 2 or len({len(f) for f in futures.values()}) != 1:
        return False
    ade = pairwise_ade(np.stack(list(futures.values())))
    return bool(np.nanmax(ade) >= tol)


def _pool_of(command: str, style: str) -> bool:
    """True when ``command`` is one of ``style``'s held-out paraphrases."""
    return command in HELD_OUT_COMMANDS.get(style, ())


def counterfactual_sample(sample: EvalSample, style: str, seed: int = 0) -> EvalSample:
    """``sample``'s state asked with ``style``'s command (see the module docstring)."""
    meta = sample.meta
    own = state_style(meta)
    futures = style_futures(meta)
    if style not in futures:
        raise ValueError(f"sample {sample.id} has no {style} future")
    qid = query_id(sample.id, style)
    old = str(meta.get("command") or "")
    held_out = _pool_of(old, own)  # any other wording (seen pool or custom): the seen pool
    new = counterfactual_command(style, sample.id, seed, held_out=held_out)
    new_meta = dict(meta)
    new_meta.update(
        style=style,
        state_style=own,
        command=new,
        counterfactual=True,
        factual_id=sample.id,
        held_out_command=held_out,
    )
    return dataclasses.replace(
        sample,
        id=qid,
        prompt=with_command(sample.prompt, old, new),
        answer=format_states(futures[style]),
        meta=new_meta,
    )


def _rank(sample_id: str) -> bytes:
    return hashlib.sha256(sample_id.encode()).digest()


def queried_states(
    samples: Sequence[EvalSample],
    mode: str = DEFAULT_MODE,
    limit: int | None = None,
    tol: float = DISTINCT_ADE_M,
) -> list[EvalSample]:
    """The samples whose state gets counterfactual queries under ``mode`` (file order kept);
    with ``limit``, at most that many (the smallest sha256 of the id)."""
    check_mode(mode)
    if mode == "none":
        return []
    chosen = [s for s in samples if mode == "all" or is_distinct(s.meta, tol)]
    if limit is not None:
        if limit < 0:
            raise ValueError(f"the counterfactual limit must be non-negative, got {limit}")
        keep = {s.id for s in sorted(chosen, key=lambda s: _rank(s.id))[:limit]}
        chosen = [s for s in chosen if s.id in keep]
    return chosen


def counterfactual_queries(
    samples: Sequence[EvalSample],
    mode: str = DEFAULT_MODE,
    limit: int | None = None,
    seed: int = 0,
    tol: float = DISTINCT_ADE_M,
) -> list[EvalSample]:
    """Every counterfactual query of ``samples`` (the other styles' commands of each queried
    state, ``STYLES`` order, state by state)."""
    out: list[EvalSample] = []
    for sample in queried_states(samples, mode, limit, tol):
        own = state_style(sample.meta)
        for style in style_futures(sample.meta):
            if style != own:
                out.append(counterfactual_sample(sample, style, seed))
    return out


def interleave(samples: Sequence[EvalSample], queries: Iterable[EvalSample]) -> list[EvalSample]:
    """Factual samples with each one's counterfactual queries right behind it, so a state's
    five questions are asked together (and concurrently with ``--concurrency``)."""
    by_state: dict[str, list[EvalSample]] = {}
    for q in queries:
        by_state.setdefault(str(q.meta["factual_id"]), []).append(q)
    out: list[EvalSample] = []
    for s in samples:
        out.append(s)
        out.extend(by_state.get(s.id, []))
    return out
