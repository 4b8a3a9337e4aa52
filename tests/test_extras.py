"""Optional dependencies: a missing extra is one line that says what to install."""

from __future__ import annotations

import sys

import pytest

from stylevla.extras import EXTRAS, MissingExtraError, install_hint, require


def test_a_missing_extra_names_its_pip_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "dspy", None)  # as if dspy were not installed
    with pytest.raises(MissingExtraError, match=r"pip install 'stylevla\[train\]'"):
        require("dspy")
    assert "stylevla[ray]" in install_hint("ray") and "--executor ray" in install_hint("ray")


def test_an_installed_extra_imports():
    assert require("numpy").__name__ == "numpy"


def test_every_extra_is_declared_in_pyproject():
    import tomllib
    from pathlib import Path

    project = tomllib.loads((Path(__file__).parents[1] / "pyproject.toml").read_text())
    extras = project["project"]["optional-dependencies"]
    assert {extra for extra, _ in EXTRAS.values()} <= set(extras)
    assert "all" in extras and "dev" in extras
    core = " ".join(project["project"]["dependencies"])
    for heavy in ("ray", "carla", "dspy", "bitsandbytes", "fastapi", "moderngl", "sentence"):
        assert heavy not in core, heavy
