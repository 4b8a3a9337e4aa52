"""Optimise the wording of the human instruction with DSPy (paper Sec. II-B).

Design:
- the program is one ``dspy.Predict`` over ``TrajectoryPlan``: inputs are the scene sections
  (frame note, Ego Vehicle History, Traffic Agents States, Goal Region: the text between the
  intro and the Style Command of an exported human turn), the style command and the image; the
  output is the trajectory JSON. The signature's *instruction* is the part being optimised: the
  template's view intro (``bev_intro`` / ``fpv_intro``) and ``answer_instruction``, joined by a
  blank line, with their ``{name}`` placeholders unfilled;
- ``ExportPromptAdapter`` sends exactly the human turn the export would write with that wording
  (image first, then one user text, no DSPy field markers), so a candidate is scored on the prompt
  the model is trained and evaluated on, not on DSPy's chat layout;
- optimiser: ``dspy.COPRO`` (instructions only, zero-shot: no demos). MIPROv2 needs ``optuna``,
  which this environment does not have, and spends extra LM calls on data summaries; COPRO with
  ``breadth = trials + 1`` and ``depth`` rounds costs ``depth * (trials + 1) * dev`` task calls
  at most (repeated candidates are answered from a cache);
- score: the mean of the paper's unified score over the dev samples (``stylevla.eval``); an
  unparseable answer, or a candidate whose wording lost a placeholder, scores 0. The best
  candidate replaces the template's wording only if it beats the baseline (ties keep the
  baseline) and still passes ``PromptTemplate``'s own checks;
- the dev set is ``dev`` samples of ``llava_val.json`` drawn with ``seed``; the API key is read
  from the environment at ``make_lm`` and never written.
"""

from __future__ import annotations

import base64
import contextlib
import dataclasses
import io
import logging
import math
import mimetypes
import os
import re
import threading
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from stylevla.dataset.instance import FUTURE_DT
from stylevla.dataset.store import atomic_write_json
from stylevla.eval.metrics import per_sample_metrics
from stylevla.eval.parse import parse_answer
from stylevla.eval.runners.base import DEFAULT_API_KEY_ENV
from stylevla.eval.score import sample_scores
from stylevla.export.answer import parse_answer_strict
from stylevla.export.llava import VIEWS, export_template, llava_path, read_llava_split
from stylevla.export.prompt_parse import parse_prompt, strip_image_token
from stylevla.export.prompts import (
    PLACEHOLDER_RE,
    PromptTemplate,
    common_values,
    fill_placeholders,
    save_template,
)
from stylevla.extras import require

dspy = require("dspy")  # the [train] extra: a clear line when it is not installed
AdapterParseError = require("dspy.utils.exceptions").AdapterParseError

#: The template field holding the answer-format wording (the other optimised field is the
#: view's intro, ``INTRO_FIELDS[view]``).
ANSWER_FIELD = "answer_instruction"
INTRO_FIELDS: dict[str, str] = {"bev": "bev_intro", "fpv": "fpv_intro"}
logger = logging.getLogger(__name__)

#: Name of the optimiser used (reported).
OPTIMIZER = "dspy.COPRO"
_PARAGRAPH_RE = re.compile(r"\n[ \t]*\n")
_MARKER_RE = re.compile(r"\[\[ ## \w+ ## \]\]")


# --------------------------------------------------------------------------- wording <-> template
def _placeholders(text: str) -> set[str]:
    return set(PLACEHOLDER_RE.findall(text))


def base_instruction(template: PromptTemplate, view: str) -> str:
    """The instruction DSPy optimises: ``template``'s intro for ``view``, a blank line, and its
    answer instruction, placeholders unfilled (they are filled per prompt by the adapter)."""
    _check_view(view)
    intro = getattr(template, INTRO_FIELDS[view]).strip()
    return f"{intro}\n\n{template.answer_instruction.strip()}"


def template_from_instruction(instruction: str, base: PromptTemplate, view: str) -> PromptTemplate:
    """Map an optimised instruction back onto ``base``: the text before the answer instruction
    becomes the view's intro, the rest ``answer_instruction``; every other field stays.

    The answer instruction starts at the first paragraph (or, in a single paragraph, the first
    line) that uses a placeholder of ``base.answer_instruction`` that the intro does not use;
    without such placeholders the last paragraphs, as many as ``base.answer_instruction`` has,
    are the answer. Raises ``ValueError`` when the split is impossible, a field lost a placeholder
    of the base wording, or ``PromptTemplate`` rejects the result (unknown placeholders)."""
    _check_view(view)
    intro_field = INTRO_FIELDS[view]
    base_intro, base_answer = getattr(base, intro_field), base.answer_instruction
    paras = [p.strip() for p in _PARAGRAPH_RE.split(instruction.strip()) if p.strip()]
    if not paras:
        raise ValueError("the instruction is empty")
    answer_keys = _placeholders(base_answer) - _placeholders(base_intro)
    marks = tuple(f"{{{k}}}" for k in sorted(answer_keys))
    if marks:
        start = next((i for i, p in enumerate(paras) if any(m in p for m in marks)), None)
        if start is None:
            raise ValueError(f"the answer instruction lost its placeholders {', '.join(marks)}")
        if start > 0:
            intro, answer = "\n\n".join(paras[:start]), "\n\n".join(paras[start:])
        else:
            lines = paras[0].split("\n")
            line = next(i for i, text in enumerate(lines) if any(m in text for m in marks))
            if line == 0:
                raise ValueError("no intro before the answer instruction")
            intro = "\n".join(lines[:line]).strip()
            answer = "\n\n".join(["\n".join(lines[line:]).strip(), *paras[1:]])
    else:
        n_answer = max(1, len([p for p in _PARAGRAPH_RE.split(base_answer.strip()) if p.strip()]))
        if len(paras) <= n_answer:
            raise ValueError(f"expected an intro and {n_answer} answer paragraph(s)")
        intro, answer = "\n\n".join(paras[:-n_answer]), "\n\n".join(paras[-n_answer:])
    for name, old, new in ((intro_field, base_intro, intro), (ANSWER_FIELD, base_answer, answer)):
        lost = sorted(_placeholders(old) - _placeholders(new))
        if lost:
            raise ValueError(f"{name} lost placeholder(s) {', '.join('{' + k + '}' for k in lost)}")
    return dataclasses.replace(base, **{intro_field: intro, ANSWER_FIELD: answer})


# --------------------------------------------------------------------------- dev set
@dataclass(frozen=True)
class PromptContext:
    """What renders a prompt for one export: the template the export was written with, its view
    and horizon, and the placeholder values that are the same for every sample."""

    base: PromptTemplate
    view: str
    horizon: float
    values: Mapping[str, str]

    def fill(self, text: str) -> str:
        """``text`` with this export's placeholder values filled in."""
        return fill_placeholders(text, self.values)

    def render(self, template: PromptTemplate, scene: str, command: str) -> str:
        """The prompt ``template`` gives for these scene sections and command: the same text
        ``bev_prompt`` / ``fpv_prompt`` write (sections joined by a blank line)."""
        sections = [
            self.fill(getattr(template, INTRO_FIELDS[self.view])),
            scene,
            "\n".join([self.fill(template.command_header), command]),
            self.fill(template.answer_instruction),
        ]
        return "\n\n".join(sections)


@dataclass(frozen=True)
class DevSample:
    """One dev sample: the model's inputs and what its answer is scored against.

    ``gt``: (T, 5) ``[x, y, v, a, heading]`` of the reference answer; ``current``: (5,) the ego
    state at t = 0, read from the last row of the history table in the prompt."""

    sample_id: str
    scene: str
    command: str
    image: str
    answer: str
    gt: np.ndarray
    current: np.ndarray


def _check_view(view: str) -> None:
    if view not in VIEWS:
        raise ValueError(f"view must be one of {', '.join(VIEWS)}, got {view!r}")


def _split_prompt(prompt: str, ctx: PromptContext, command: str) -> str:
    """The scene sections of an exported prompt (between the intro and the Style Command)."""
    head = ctx.fill(getattr(ctx.base, INTRO_FIELDS[ctx.view])) + "\n\n"
    tail = (
        "\n\n"
        + "\n".join([ctx.fill(ctx.base.command_header), command])
        + "\n\n"
        + ctx.fill(ctx.base.answer_instruction)
    )
    if (
        len(prompt) <= len(head) + len(tail)
        or not prompt.startswith(head)
        or not prompt.endswith(tail)
    ):
        raise ValueError(
            "the human turn does not match the export's prompt template (export_meta.json); "
            "re-export the dataset"
        )
    return prompt[len(head) : len(prompt) - len(tail)]


def load_dev_set(
    export_dir: str | os.PathLike[str], view: str = "bev", dev: int = 16, seed: int = 0
) -> tuple[PromptContext, list[DevSample]]:
    """``dev`` samples of ``EXPORT_DIR/llava_val.json`` (all if fewer), drawn with a
    ``numpy.random.default_rng(seed)`` permutation and kept in file order, with the context
    that renders their prompts. Raises ``ValueError`` for an empty val split, a view other than
    the export's, or human turns that do not match the export's template."""
    _check_view(view)
    if dev < 1:
        raise ValueError(f"dev must be at least 1, got {dev}")
    export_dir = Path(export_dir)
    path = llava_path(export_dir, "val")
    try:
        records = read_llava_split(export_dir, "val")
    except FileNotFoundError as exc:
        raise ValueError(str(exc)) from None
    if not records:
        raise ValueError(f"{path} is empty; export with a positive val share")
    views = sorted({r["meta"]["view"] for r in records})
    if views != [view]:
        raise ValueError(f"{export_dir} was exported for view {', '.join(views)}, not {view!r}")
    horizons = sorted({float(r["meta"]["horizon"]) for r in records})
    if len(horizons) != 1:
        raise ValueError(f"{path} mixes horizons {horizons}")
    horizon = horizons[0]
    ctx = PromptContext(export_template(export_dir), view, horizon, common_values(horizon))
    order = np.random.default_rng(seed).permutation(len(records))[:dev]
    samples = []
    for i in sorted(int(k) for k in order):
        rec = records[i]
        human, gpt = rec["conversations"][0]["value"], rec["conversations"][1]["value"]
        prompt = strip_image_token(human)
        command = rec["meta"]["command"]
        try:
            scene = _split_prompt(prompt, ctx, command)
            current = parse_prompt(prompt, ctx.base).current_state
        except ValueError as exc:
            raise ValueError(f"{path}, sample {rec['id']}: {exc}") from None
        samples.append(
            DevSample(
                sample_id=rec["id"],
                scene=scene,
                command=command,
                image=str(export_dir / rec["image"]),
                answer=gpt,
                gt=parse_answer_strict(gpt),
                current=current,
            )
        )
    return ctx, samples


# --------------------------------------------------------------------------- scoring
def score_answer(text: str, sample: DevSample, horizon: float) -> tuple[float, str | None]:
    """The unified score (``stylevla.eval``) of answer ``text`` for ``sample`` and the parse
    failure (``None`` if it parsed); a failed generation scores 0."""
    gt = np.asarray(sample.gt, dtype=np.float64)
    result = parse_answer(text or "", horizon_s=horizon, dt=FUTURE_DT)
    states = None if result.states is None else np.asarray(result.states, dtype=np.float64)
    ok = bool(result.ok) and states is not None and states.shape == gt.shape
    failure = None if ok else (result.failure or "wrong_length")
    pred = states if ok else np.full_like(gt, np.nan)
    valid = np.array([ok])
    current = np.asarray(sample.current, dtype=np.float64)[None]
    per_sample = per_sample_metrics(pred[None], gt[None], valid, current, dt=FUTURE_DT)
    score = float(np.asarray(sample_scores(per_sample, valid), dtype=np.float64)[0])
    return (score if math.isfinite(score) else 0.0), failure


class ScoreLedger:
    """Every answer and score per (instruction, sample), shared by all copies of the program
    (DSPy deep-copies programs per candidate; ``__deepcopy__`` returns the same ledger), so a
    candidate proposed twice costs no second LM call and the report sees every evaluation."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.answers: dict[tuple[str, tuple[str, str, str]], str] = {}
        self.scores: dict[str, dict[str, tuple[float, str | None]]] = {}
        self.problems: dict[str, str] = {}
        self.lm_calls = 0

    def __deepcopy__(self, memo: dict[int, Any]) -> ScoreLedger:
        return self

    def cached(self, instruction: str, key: tuple[str, str, str]) -> str | None:
        """The stored answer of ``instruction`` for the inputs ``key``, if any."""
        with self._lock:
            return self.answers.get((instruction, key))

    def store(self, instruction: str, key: tuple[str, str, str], answer: str) -> None:
        """Remember an answer the LM gave (counts one LM call)."""
        with self._lock:
            self.answers[(instruction, key)] = answer
            self.lm_calls += 1

    def invalid(self, instruction: str, problem: str) -> None:
        """Mark ``instruction`` as not mappable onto the template."""
        with self._lock:
            self.problems.setdefault(instruction, problem)

    def record(self, instruction: str, sample_id: str, score: float, failure: str | None) -> None:
        """Store the score of ``instruction`` on one sample (first seen order is kept)."""
        with self._lock:
            self.scores.setdefault(instruction, {})[sample_id] = (score, failure)


# --------------------------------------------------------------------------- DSPy program
class TrajectoryPlan(dspy.Signature):
    """Plan the ego vehicle's future trajectory."""

    scene: str = dspy.InputField(
        desc="frame note, ego vehicle history, traffic agents states and goal region"
    )
    command: str = dspy.InputField(desc="the style command")
    image: str = dspy.InputField(desc="path of the rendered view")
    answer: str = dspy.OutputField(desc='the future ego states as JSON: {"states": [...]}')


def _image_part(path: str) -> dict[str, Any]:
    mime = mimetypes.guess_type(path)[0] or "image/png"
    data = base64.b64encode(Path(path).read_bytes()).decode("ascii")
    return {"type": "image_url", "image_url": {"url": f"data:{mime};base64,{data}"}}


class ExportPromptAdapter(dspy.Adapter):
    """Formats a call as the exported human turn (image, then the prompt text) and takes the
    whole completion as the answer; no system message, no demos, no field markers."""

    def __init__(self, ctx: PromptContext, with_image: bool = True) -> None:
        super().__init__()
        self.ctx = ctx
        self.with_image = with_image

    def format(
        self,
        signature: type[dspy.Signature],
        demos: list[dict[str, Any]],
        inputs: dict[str, Any],
    ) -> list[dict[str, Any]]:
        """One user message: the prompt ``signature.instructions`` words, with the image."""
        template = template_from_instruction(signature.instructions, self.ctx.base, self.ctx.view)
        text = self.ctx.render(template, inputs["scene"], inputs["command"])
        image = inputs.get("image") or ""
        if self.with_image and image:
            return [
                {"role": "user", "content": [_image_part(image), {"type": "text", "text": text}]}
            ]
        return [{"role": "user", "content": text}]

    def parse(self, signature: type[dspy.Signature], completion: str) -> dict[str, Any]:
        """The completion as the ``answer`` (DSPy field markers, as ``DummyLM`` writes them,
        are removed)."""
        return {"answer": _MARKER_RE.sub("", completion or "").strip()}


class TrajectoryProgram(dspy.Module):
    """One ``Predict`` whose instruction is the candidate wording; answers go through
    ``ExportPromptAdapter`` at temperature 0, repeated inputs are answered from the ledger, and a
    wording that cannot be mapped back onto the template is not sent to the LM (answer "")."""

    def __init__(self, ctx: PromptContext, ledger: ScoreLedger, with_image: bool = True) -> None:
        super().__init__()
        instruction = base_instruction(ctx.base, ctx.view)
        self.predict = dspy.Predict(TrajectoryPlan.with_instructions(instruction), temperature=0.0)
        self.adapter = ExportPromptAdapter(ctx, with_image)
        self.ctx = ctx
        self.ledger = ledger

    def forward(self, scene: str, command: str, image: str = "") -> dspy.Prediction:
        """The answer of the current instruction for one sample."""
        instruction = self.predict.signature.instructions
        key = (scene, command, image)
        cached = self.ledger.cached(instruction, key)
        if cached is not None:
            return dspy.Prediction(answer=cached, instruction=instruction)
        try:
            template_from_instruction(instruction, self.ctx.base, self.ctx.view)
        except ValueError as exc:
            self.ledger.invalid(instruction, str(exc))
            return dspy.Prediction(answer="", instruction=instruction)
        try:
            with dspy.context(adapter=self.adapter):
                answer = self.predict(scene=scene, command=command, image=image).answer or ""
        except AdapterParseError:  # an empty completion: a failed generation
            answer = ""
        self.ledger.store(instruction, key, answer)
        return dspy.Prediction(answer=answer, instruction=instruction)


# --------------------------------------------------------------------------- optimisation
def _examples(samples: Sequence[DevSample]) -> list[dspy.Example]:
    return [
        dspy.Example(
            scene=s.scene, command=s.command, image=s.image, sample_id=s.sample_id
        ).with_inputs("scene", "command", "image")
        for s in samples
    ]


def _candidate_rows(
    ledger: ScoreLedger, samples: Sequence[DevSample], base_key: str
) -> list[dict[str, Any]]:
    """One row per evaluated instruction (first evaluation first); missing samples score 0."""
    rows = []
    for instruction, scores in ledger.scores.items():
        failures = Counter(f for _, f in scores.values() if f is not None)
        problem = ledger.problems.get(instruction)
        rows.append(
            {
                "instruction": instruction,
                "baseline": instruction == base_key,
                "score": sum(s for s, _ in scores.values()) / len(samples),
                "scored": len(scores),
                "failures": dict(sorted(failures.items())),
                "valid": problem is None,
                "problem": problem,
            }
        )
    return rows


def optimize_prompt(
    export_dir: str | os.PathLike[str],
    lm: dspy.BaseLM,
    view: str = "bev",
    dev: int = 16,
    trials: int = 4,
    seed: int = 0,
    *,
    depth: int = 1,
    prompt_lm: dspy.BaseLM | None = None,
    with_image: bool = True,
    init_temperature: float = 1.0,
    num_threads: int = 1,
) -> tuple[PromptTemplate, dict[str, Any]]:
    """Tune the intro and answer instruction of the export's template with ``dspy.COPRO``.

    ``lm`` answers the planning prompts (temperature 0), ``prompt_lm`` (default ``lm``) proposes
    ``trials`` rewrites per round for ``depth`` rounds at ``init_temperature``; each candidate is
    scored by the mean unified score over ``dev`` samples of ``llava_val.json`` (``seed`` picks
    them). ``with_image`` sends the rendered view with each prompt (turn it off for text-only
    endpoints). ``num_threads > 1`` evaluates in parallel (faster, but an LM that answers in call
    order, like ``DummyLM`` with a list, is then no longer deterministic).

    Returns the template (the export's own if nothing beat it) and a report: ``baseline_score``,
    ``best_score``, ``improved``, ``candidates`` (every instruction tried, with its score, parse
    failures and whether it maps onto the template), ``n_candidates``, ``lm_calls``, the
    settings, and ``optimizer_error`` (``None``, or why COPRO stopped early: the candidates
    scored until then still count; the baseline is always scored first)."""
    if trials < 1:
        raise ValueError(f"trials must be at least 1, got {trials}")
    if depth < 1:
        raise ValueError(f"depth must be at least 1, got {depth}")
    ctx, samples = load_dev_set(export_dir, view, dev, seed)
    by_id = {s.sample_id: s for s in samples}
    ledger = ScoreLedger()

    def metric(example: dspy.Example, pred: dspy.Prediction, trace: Any = None) -> float:
        sample = by_id[example.sample_id]
        score, failure = score_answer(pred.answer, sample, ctx.horizon)
        ledger.record(pred.instruction, sample.sample_id, score, failure)
        return score

    program = TrajectoryProgram(ctx, ledger, with_image)
    base_key = program.predict.signature.instructions
    trainset = _examples(samples)
    eval_kwargs = {"num_threads": num_threads, "display_progress": False, "display_table": False}
    separate = prompt_lm is not None and prompt_lm is not lm
    with dspy.context(lm=lm):
        dspy.Evaluate(devset=trainset, metric=metric, **eval_kwargs)(program)
        copro = dspy.COPRO(
            prompt_model=prompt_lm if separate else None,  # None: the context's LM proposes
            metric=metric,
            breadth=trials + 1,
            depth=depth,
            init_temperature=init_temperature,
        )
        # COPRO prints the prompt model's whole history (eagerly built debug messages) when it
        # has a prompt model of its own; keep stdout for our output.
        quiet = contextlib.redirect_stdout(io.StringIO()) if separate else contextlib.nullcontext()
        optimizer_error = None
        try:
            with quiet:
                copro.compile(program, trainset=trainset, eval_kwargs=eval_kwargs)
        except Exception as exc:  # e.g. a proposal the proposer LM did not format: keep the rest
            optimizer_error = f"{type(exc).__name__}: {exc}"[:500]
            logger.warning("COPRO stopped early (%s); choosing among the candidates tried", exc)

    rows = _candidate_rows(ledger, samples, base_key)
    baseline = next((r for r in rows if r["baseline"]), None)
    if baseline is None:  # every call raised (Evaluate logs each error)
        raise RuntimeError(
            "the LM answered none of the dev prompts with the baseline wording; check the model "
            "name, the endpoint and the API key variable"
        )
    best = max((r for r in rows if r["valid"]), key=lambda r: r["score"], default=baseline)
    improved = best["score"] > baseline["score"]
    template = (
        template_from_instruction(best["instruction"], ctx.base, view) if improved else ctx.base
    )
    report = {
        "optimizer": OPTIMIZER,
        "settings": {
            "view": view,
            "horizon": ctx.horizon,
            "dev": len(samples),
            "trials": trials,
            "depth": depth,
            "breadth": trials + 1,
            "seed": seed,
            "with_image": with_image,
            "init_temperature": init_temperature,
        },
        "dev_ids": [s.sample_id for s in samples],
        "baseline_score": baseline["score"],
        "best_score": best["score"] if improved else baseline["score"],
        "improved": improved,
        "n_candidates": len(rows),
        "lm_calls": ledger.lm_calls,
        "candidates": rows,
        "optimizer_error": optimizer_error,
        "fields": {
            INTRO_FIELDS[view]: getattr(template, INTRO_FIELDS[view]),
            ANSWER_FIELD: template.answer_instruction,
        },
    }
    return template, report


# --------------------------------------------------------------------------- CLI glue
def make_lm(model: str, base_url: str, api_key_env: str = DEFAULT_API_KEY_ENV) -> dspy.LM:
    """A ``dspy.LM`` for an OpenAI-compatible endpoint; the key is taken from the environment
    variable ``api_key_env`` (``"none"`` if unset, for local servers) and never stored by us."""
    return dspy.LM(
        "openai/" + model,
        api_base=base_url,
        api_key=os.environ.get(api_key_env, "none"),
        cache=False,
    )


def report_path(out: str | os.PathLike[str]) -> Path:
    """Where ``main_optimize`` writes the report beside ``out``: ``NAME.report.json``."""
    out = Path(out)
    return out.with_name(out.stem + ".report.json")


def main_optimize(
    export_dir: str | os.PathLike[str],
    out: str | os.PathLike[str],
    model: str,
    base_url: str,
    api_key_env: str = DEFAULT_API_KEY_ENV,
    view: str = "bev",
    dev: int = 16,
    trials: int = 4,
    seed: int = 0,
    *,
    depth: int = 1,
    with_image: bool = True,
) -> dict[str, Any]:
    """``stylevla prompt optimize``: build the LM, optimise, write the template to ``out``
    (``load_template`` / ``export_dataset(..., template=...)`` read it) and the report to
    ``report_path(out)``. Returns the report (with ``template`` and ``report`` paths); it names
    the model, endpoint and key variable, never the key."""
    lm = make_lm(model, base_url, api_key_env)
    template, report = optimize_prompt(
        export_dir,
        lm,
        view=view,
        dev=dev,
        trials=trials,
        seed=seed,
        depth=depth,
        with_image=with_image,
    )
    out = Path(out)
    save_template(out, template)
    report = {
        "export_dir": str(export_dir),
        "model": model,
        "base_url": base_url,
        "api_key_env": api_key_env,
        **report,
        "template": str(out),
        "report": str(report_path(out)),
    }
    atomic_write_json(report_path(out), report)
    return report
