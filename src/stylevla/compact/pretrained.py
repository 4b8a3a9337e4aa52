"""``compact:pretrained`` — the compact model that ships inside the package.

Design (issue: the real corpus, item 5): the best compact model trained on the real corpus'
training maps is saved with ``save_model`` (the same files as any RUN_DIR's ``final/``) into
``stylevla/data/pretrained/FOLDER/`` beside its model card (``MODEL_CARD.md``: data, split,
config, the measured results on held-out maps, what it is not good for). ``compact:pretrained``
is the best by the issue's open-loop Score (the FPV model since 2026-12-24);
``compact:pretrained-bev`` the BEV model shipped before it, which drives better in closed loop
(``docs/closed_loop.md``); ``compact:pretrained-route`` the FPV model trained on prompts with the
route section (``export --route``), the most accurate on held-out maps but asked only with that
section (a plain prompt is refused by name), so not the default. Every other ``compact:`` spec is a path. A package installed without
the folder (a stripped wheel) gets one clear error naming it.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

#: The name after ``compact:`` that means the shipped model (the best open-loop one).
PRETRAINED_SPEC = "pretrained"
#: The shipped BEV model: the better driver in closed loop (docs/closed_loop.md).
PRETRAINED_BEV_SPEC = "pretrained-bev"
#: The shipped FPV model of prompts with the route section (``export --route``).
PRETRAINED_ROUTE_SPEC = "pretrained-route"
#: Folder under ``stylevla/data/pretrained/`` of each shipped model's spec.
PRETRAINED_FOLDERS = {
    PRETRAINED_SPEC: "compact_fpv_corpus",
    PRETRAINED_BEV_SPEC: "compact_bev_corpus",
    PRETRAINED_ROUTE_SPEC: "compact_fpv_route_corpus",
}
#: Its model card, beside the weights.
MODEL_CARD_NAME = "MODEL_CARD.md"


def pretrained_dir(spec: str = PRETRAINED_SPEC) -> Path:
    """The folder of a shipped compact model (``save_model``'s files and the model card)."""
    folder = Path(
        str(resources.files("stylevla") / "data" / "pretrained" / PRETRAINED_FOLDERS[spec])
    )
    if not (folder / "model.pt").is_file():
        raise FileNotFoundError(
            f"compact:{spec}: the shipped model is missing from this installation "
            f"({folder}); reinstall stylevla with its package data"
        )
    return folder


def resolve_model_path(name: str) -> Path:
    """The model folder a ``compact:NAME`` spec means: a shipped model for ``pretrained``,
    ``pretrained-bev`` and ``pretrained-route``, else the path as given."""
    return pretrained_dir(name) if name in PRETRAINED_FOLDERS else Path(name)
