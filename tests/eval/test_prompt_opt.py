"""Prompt optimisation with DSPy (COPRO) against DSPy's ``DummyLM`` on a tiny real export.

The dummy LM answers by substring of the last message: instruction proposals for COPRO's two
proposer signatures, a valid trajectory for prompts worded with the "good" candidate, and prose
(a failed generation, score 0) for every other prompt, so the good wording must win."""

from __future__ import annotations

import json
import re
from pathlib import Path

import dspy
import pytest
from dspy.utils.dummies import DummyLM

from stylevla.eval import prompt_opt
from stylevla.eval.prompt_opt import (
    ScoreLedger,
    TrajectoryProgram,
    base_instruction,
    load_dev_set,
    main_optimize,
    optimize_prompt,
    report_path,
    template_from_instruction,
)
from stylevla.export.llava import export_dataset, llava_path
from stylevla.export.prompts import DEFAULT_TEMPLATE, PromptTemplate, load_template

GOOD_MARK = "Read the style command twice before planning."
_PLACEHOLDER = re.compile(r"\{([A-Za-z_][A-Za-z0-9_]*)\}")


def _placeholders(text: str) -> set[str]:
    return set(_PLACEHOLDER.findall(text))


def _good_instruction() -> str:
    return f"{DEFAULT_TEMPLATE.bev_intro} {GOOD_MARK}\n\n{DEFAULT_TEMPLATE.answer_instruction}"


#: A second-round proposal that dropped {n_states} (must be rejected, never sent to the LM).
BAD_INSTRUCTION = (
    "You plan for an automated vehicle within {radius} m.\n\n"
    'Answer with JSON states every {dt} s up to {horizon} s: {"states": [...]}'
)


@pytest.fixture(scope="module")
def val_export(export_data, tmp_path_factory) -> Path:
    """A BEV export whose val split holds half the scenarios (so it has enough samples)."""
    out = tmp_path_factory.mktemp("prompt_opt") / "export"
    export_dataset(export_data.data_dir, out, view="bev", horizon=3.0, ratios=(0.5, 0.5, 0.0))
    return out


def _dummy(export_dir: Path) -> DummyLM:
    first = json.loads(llava_path(export_dir, "val").read_text(encoding="utf-8"))[0]
    trajectory = first["conversations"][1]["value"]
    return DummyLM(
        {
            "attempted_instructions": {
                "proposed_instruction": BAD_INSTRUCTION,
                "proposed_prefix_for_output_field": "Answer:",
            },
            "basic_instruction": {
                "proposed_instruction": _good_instruction(),
                "proposed_prefix_for_output_field": "Answer:",
            },
            GOOD_MARK: {"answer": trajectory},
            "Style Command": {"answer": "I would drive carefully."},
        }
    )


def _run(export_dir: Path, **kwargs):
    kwargs = {"dev": 4, "trials": 2, "seed": 3, "depth": 2, "with_image": False, **kwargs}
    return optimize_prompt(export_dir, _dummy(export_dir), view="bev", **kwargs)


def test_base_instruction_round_trips():
    for view in ("bev", "fpv"):
        back = template_from_instruction(
            base_instruction(DEFAULT_TEMPLATE, view), DEFAULT_TEMPLATE, view
        )
        assert back == DEFAULT_TEMPLATE


def test_instruction_mapping_keeps_placeholders():
    good = template_from_instruction(_good_instruction(), DEFAULT_TEMPLATE, "bev")
    assert good.bev_intro.endswith(GOOD_MARK)
    assert good.answer_instruction == DEFAULT_TEMPLATE.answer_instruction
    one_paragraph = "Plan within {radius} m.\nGive {n_states} states every {dt} s to {horizon} s."
    split = template_from_instruction(one_paragraph, DEFAULT_TEMPLATE, "bev")
    assert split.bev_intro == "Plan within {radius} m."
    assert split.answer_instruction.startswith("Give {n_states}")
    with pytest.raises(ValueError, match="n_states"):
        template_from_instruction(BAD_INSTRUCTION, DEFAULT_TEMPLATE, "bev")
    with pytest.raises(ValueError, match="radius"):
        template_from_instruction(
            "Plan well.\n\n" + DEFAULT_TEMPLATE.answer_instruction, DEFAULT_TEMPLATE, "bev"
        )
    with pytest.raises(ValueError, match="unknown placeholder"):
        template_from_instruction(
            "Plan within {radius} m at {speed}.\n\n" + DEFAULT_TEMPLATE.answer_instruction,
            DEFAULT_TEMPLATE,
            "bev",
        )


def test_adapter_sends_the_exported_human_turn(val_export):
    ctx, samples = load_dev_set(val_export, "bev", dev=2, seed=0)
    records = {
        r["id"]: r for r in json.loads(llava_path(val_export, "val").read_text(encoding="utf-8"))
    }
    lm = DummyLM([{"answer": samples[0].answer}])
    program = TrajectoryProgram(ctx, ScoreLedger(), with_image=True)
    with dspy.context(lm=lm):
        pred = program(scene=samples[0].scene, command=samples[0].command, image=samples[0].image)
    assert pred.answer == samples[0].answer
    (message,) = lm.history[-1]["messages"]
    image, text = message["content"]
    assert image["type"] == "image_url" and image["image_url"]["url"].startswith("data:image/png")
    human = records[samples[0].sample_id]["conversations"][0]["value"]
    assert "<image>\n" + text["text"] == human
    assert samples[0].current.shape == (5,)


def test_optimize_writes_a_better_template_deterministically(val_export, tmp_path):
    template, report = _run(val_export)
    assert report["optimizer"] == "dspy.COPRO"
    assert report["baseline_score"] == 0.0
    assert 0.0 < report["best_score"] <= 1.0 and report["improved"]
    assert GOOD_MARK in template.bev_intro
    for name, value in DEFAULT_TEMPLATE.to_dict().items():
        assert _placeholders(value) <= _placeholders(getattr(template, name)), name
    rows = {r["instruction"]: r for r in report["candidates"]}
    assert rows[base_instruction(DEFAULT_TEMPLATE, "bev")]["baseline"]
    assert (
        rows[BAD_INSTRUCTION]["valid"] is False and "n_states" in rows[BAD_INSTRUCTION]["problem"]
    )
    assert rows[BAD_INSTRUCTION]["score"] == 0.0
    assert report["n_candidates"] == 3 and report["settings"]["dev"] == 4
    # the baseline, then the good wording: 4 calls each (repeats come from the cache)
    assert report["lm_calls"] == 8

    again_template, again_report = _run(val_export)
    assert again_template == template and again_report == report
    other = _run(val_export, seed=4)[1]
    assert other["dev_ids"] != report["dev_ids"]

    # the template is usable by the export, and the new export is a valid dev set again
    out = tmp_path / "opt.json"
    out.write_text(json.dumps(template.to_dict()), encoding="utf-8")
    loaded = load_template(out)
    assert loaded == template
    data_dir = Path(
        json.loads((val_export / "export_meta.json").read_text())["settings"]["data_dir"]
    )
    export2 = tmp_path / "export2"
    export_dataset(
        data_dir, export2, view="bev", horizon=3.0, ratios=(0.5, 0.5, 0.0), template=loaded
    )
    ctx2, samples2 = load_dev_set(export2, "bev", dev=2)
    assert ctx2.base == loaded and GOOD_MARK in llava_path(export2, "val").read_text()
    assert len(samples2) == 2


def test_separate_prompt_lm_and_optimizer_errors(val_export, capsys):
    task = _dummy(val_export)
    template, report = optimize_prompt(
        val_export, task, dev=2, trials=1, with_image=False, prompt_lm=_dummy(val_export)
    )
    assert report["improved"] and report["optimizer_error"] is None
    assert "basic_instruction" not in capsys.readouterr().out  # COPRO's history dump is muted
    # a proposer that answers nothing usable: COPRO fails, the baseline still stands
    broken = DummyLM({"Style Command": {"answer": "no"}})
    template, report = optimize_prompt(val_export, broken, dev=2, trials=1, with_image=False)
    assert template == DEFAULT_TEMPLATE and not report["improved"]
    assert report["optimizer_error"] and report["n_candidates"] == 1


def test_main_optimize_never_writes_the_key(val_export, tmp_path, monkeypatch):
    secret = "sk-test-0123456789abcdef"
    monkeypatch.setenv("STYLEVLA_TEST_KEY", secret)
    built = []
    real_make_lm = prompt_opt.make_lm

    def fake_make_lm(model: str, base_url: str, api_key_env: str):
        built.append(real_make_lm(model, base_url, api_key_env))  # reads the key, no call
        return _dummy(val_export)

    monkeypatch.setattr(prompt_opt, "make_lm", fake_make_lm)
    out = tmp_path / "tuned" / "template.json"
    report = main_optimize(
        val_export,
        out,
        model="dummy-vlm",
        base_url="http://localhost:9/v1",
        api_key_env="STYLEVLA_TEST_KEY",
        dev=3,
        trials=1,
        seed=0,
        with_image=False,
    )
    assert built[0].kwargs["api_key"] == secret and built[0].model == "openai/dummy-vlm"
    assert isinstance(load_template(out), PromptTemplate)
    assert report["improved"] and report["api_key_env"] == "STYLEVLA_TEST_KEY"
    for path in (out, report_path(out)):
        assert secret not in path.read_text(encoding="utf-8")
    assert json.loads(report_path(out).read_text())["best_score"] == report["best_score"]


def test_make_lm_defaults_to_no_key(monkeypatch):
    monkeypatch.delenv("STYLEVLA_UNSET_KEY", raising=False)
    lm = prompt_opt.make_lm("m", "http://localhost:9/v1", "STYLEVLA_UNSET_KEY")
    assert lm.kwargs["api_key"] == "none" and lm.kwargs["api_base"] == "http://localhost:9/v1"


def test_view_mismatch_and_empty_dev(val_export):
    with pytest.raises(ValueError, match="view"):
        load_dev_set(val_export, "fpv")
    with pytest.raises(ValueError, match="dev"):
        load_dev_set(val_export, "bev", dev=0)
