"""``compact:pretrained`` — the compact model that ships inside the package.

Design (issue: the real corpus, item 5): the best compact model trained on the real corpus'
training maps is saved with ``save_model`` (the same files as any RUN_DIR's ``final/``) into
``stylevla/data/pretrained/PRETRAINED_NAME/`` beside its model card (``MODEL_CARD.md``: data,
split, config, the measured results on held-out maps, what it is not good for). The spec
``compact:pretrained`` resolves to that folder; every other ``compact:`` spec is a path. A
package installed without the folder (a stripped wheel) gets one clear error naming it.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

#: The name after ``compact:`` that means the shipped model.
PRETRAINED_SPEC = "pretrained"
#: The shipped model's folder under ``stylevla/data/pretrained/``.
PRETRAINED_NAME = "compact_bev_corpus"
#: Its model card, beside the weights.
MODEL_CARD_NAME = "MODEL_CARD.md"


def pretrained_dir() -> Path:
    """The folder of the shipped compact model (``save_model``'s files and the model card)."""
    folder = Path(str(resources.files("stylevla") / "data" / "pretrained" / PRETRAINED_NAME))
    if not (folder / "model.pt").is_file():
        raise FileNotFoundError(
            f"compact:{PRETRAINED_SPEC}: the shipped model is missing from this installation "
            f"({folder}); reinstall stylevla with its package data"
        )
    return folder


def resolve_model_path(name: str) -> Path:
    """The model folder a ``compact:NAME`` spec means: the shipped model for ``pretrained``,
    else the path as given."""
    return pretrained_dir() if name == PRETRAINED_SPEC else Path(name)
