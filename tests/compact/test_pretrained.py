"""The shipped compact model: ``compact:pretrained`` loads from the package, answers the prompts
of a real export as valid trajectories, and carries a model card with its measured results."""

from __future__ import annotations

import json

import pytest

from stylevla.compact.pretrained import (
    MODEL_CARD_NAME,
    PRETRAINED_BEV_SPEC,
    PRETRAINED_ROUTE_SPEC,
    PRETRAINED_SPEC,
    pretrained_dir,
    resolve_model_path,
)
from stylevla.eval.runners import make_runner
from stylevla.eval.samples import load_samples
from stylevla.export.answer import parse_answer_strict


def test_the_shipped_model_is_in_the_package_with_its_card():
    folder = pretrained_dir()
    assert resolve_model_path(PRETRAINED_SPEC) == folder
    card = (folder / MODEL_CARD_NAME).read_text()
    for must in ("held-out maps", "Score", "CTRA", "split", "compact_fpv.yaml"):
        assert must in card, must
    assert sum(p.stat().st_size for p in folder.iterdir()) < 20 * 2**20  # "a few MB"
    config = json.loads((folder / "model_config.json").read_text())
    assert config["image_size"] > 0


def test_the_bev_model_ships_beside_it_and_each_knows_its_view():
    from stylevla.compact.train import load_model_view

    bev = resolve_model_path(PRETRAINED_BEV_SPEC)
    assert bev == pretrained_dir(PRETRAINED_BEV_SPEC) != pretrained_dir()
    assert load_model_view(bev) == "bev" and load_model_view(pretrained_dir()) == "fpv"
    assert "compact_bev.yaml" in (bev / MODEL_CARD_NAME).read_text()
    assert sum(p.stat().st_size for p in bev.iterdir()) < 20 * 2**20


def test_the_route_model_ships_and_answers_only_prompts_with_the_route(tmp_path):
    """``compact:pretrained-route`` (FPV, trained on ``export --route`` prompts) answers a real
    FPV export written with the section, and refuses the same prompts without it by name."""
    from stylevla.compact.train import load_model_template, load_model_view
    from stylevla.export.llava import export_dataset
    from stylevla.export.prompts import ROUTE_TEMPLATE, has_route_section

    from ..dataset.conftest import build_route_data

    folder = resolve_model_path(PRETRAINED_ROUTE_SPEC)
    assert folder == pretrained_dir(PRETRAINED_ROUTE_SPEC) != pretrained_dir()
    assert load_model_view(folder) == "fpv" and has_route_section(load_model_template(folder))
    card = (folder / MODEL_CARD_NAME).read_text()
    assert "--route" in card and "held-out maps" in card
    assert sum(p.stat().st_size for p in folder.iterdir()) < 20 * 2**20
    data_dir, _ = build_route_data(tmp_path, views=("fpv",))
    routed, plain = tmp_path / "routed", tmp_path / "plain"
    export_dataset(data_dir, routed, view="fpv", include_all=True, template=ROUTE_TEMPLATE)
    export_dataset(data_dir, plain, view="fpv", include_all=True)
    runner = make_runner(f"compact:{PRETRAINED_ROUTE_SPEC}", threads=1, export_dir=routed)
    for sample in load_samples(routed, "test"):
        assert parse_answer_strict(runner.predict(sample)).shape == (6, 5)
    with pytest.raises(ValueError, match="Route Ahead"):
        runner.predict(load_samples(plain, "test")[0])


def test_other_compact_names_stay_paths(tmp_path):
    assert resolve_model_path(str(tmp_path)) == tmp_path


def test_compact_pretrained_answers_a_real_export(compact_fpv_export):
    runner = make_runner(f"compact:{PRETRAINED_SPEC}", threads=1, export_dir=compact_fpv_export)
    assert runner.name == "compact:pretrained" and runner.view == "fpv"
    samples = load_samples(compact_fpv_export, "test")[:8]
    assert samples
    for sample in samples:
        states = parse_answer_strict(runner.predict(sample))
        assert states.shape[0] == 6 and states.shape[1] == 5


def test_a_missing_model_folder_is_a_clear_error(monkeypatch, tmp_path):
    import stylevla.compact.pretrained as pretrained

    monkeypatch.setitem(pretrained.PRETRAINED_FOLDERS, PRETRAINED_SPEC, "no_such_model")
    with pytest.raises(FileNotFoundError, match="compact:pretrained: the shipped model is missing"):
        pretrained.pretrained_dir()
