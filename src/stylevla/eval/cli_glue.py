"""Plain functions behind ``stylevla eval`` and ``stylevla serve`` (the click layer calls these).

Design: option values arrive as plain arguments; only the settings a runner family knows are
passed on (baselines take none), so one set of CLI options serves every MODEL.
``stylevla eval`` builds its runner with ``runner_from_options`` and then calls
``eval.run.run_predictions`` and ``eval.evaluate.evaluate_run``.
"""

from __future__ import annotations

import os

from stylevla.eval.runners import make_runner
from stylevla.eval.runners.base import DEFAULT_API_KEY_ENV, Runner
from stylevla.extras import require


def runner_from_options(
    model: str,
    base_url: str | None = None,
    api_key_env: str = DEFAULT_API_KEY_ENV,
    export_dir: str | os.PathLike[str] | None = None,
    temperature: float | None = None,
    max_tokens: int | None = None,
    timeout: float | None = None,
    max_retries: int | None = None,
    rate_limit: float | None = None,
    device: str | None = None,
    dtype: str | None = None,
) -> Runner:
    """The runner for ``model`` with the options that apply to its family (``None`` = default)."""
    if model.startswith("openai:"):
        opts = {
            "temperature": temperature,
            "max_tokens": max_tokens,
            "timeout": timeout,
            "max_retries": max_retries,
            "rate_limit": rate_limit,
        }
        settings = {k: v for k, v in opts.items() if v is not None}
        return make_runner(model, base_url=base_url, api_key_env=api_key_env, **settings)
    if model.startswith("hf:"):
        from pathlib import Path

        for part in model[len("hf:") :].split(":"):
            if part and Path(part).is_file():
                raise ValueError(f"{part} is a file; hf:PATH[:ADAPTER] takes model folders")
        opts = {"max_new_tokens": max_tokens, "device": device, "dtype": dtype}
        return make_runner(model, **{k: v for k, v in opts.items() if v is not None})
    return make_runner(model, export_dir=export_dir)


def check_style_filters(path: str | os.PathLike[str]) -> None:
    """``ValueError`` unless ``path`` is an export's ``style_filters.json`` (readable, per-style
    Gaussians of the 2 Hz answer features). A dataset's ``filter.json`` is refused: it is fitted
    on the planner's 0.1 s features, which a model's 0.5 s answer cannot be compared with."""
    import json
    from pathlib import Path

    from stylevla import folders
    from stylevla.dataset.conformance import load_filters
    from stylevla.dataset.store import FILTER_NAME

    path = Path(path)
    if path.name == FILTER_NAME and folders.is_kind(path.parent, folders.DATASET):
        raise ValueError(
            f"{path} is a dataset's conformance filter (0.1 s features); pass an export's "
            "style_filters.json (fitted on the 0.5 s answers, like the model's)"
        )
    try:
        filters, _ = load_filters(path)
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
        if isinstance(exc, json.JSONDecodeError):
            exc = "not JSON"
        raise ValueError(f"{path} is not a style_filters.json ({exc})") from None
    if not filters:
        raise ValueError(f"{path} holds no per-style filters")


def main_serve(
    model: str,
    host: str = "127.0.0.1",
    port: int = 8000,
    export_dir: str | os.PathLike[str] | None = None,
    base_url: str | None = None,
    api_key_env: str = DEFAULT_API_KEY_ENV,
    *,
    max_tokens: int | None = None,
    device: str | None = None,
    dtype: str | None = None,
    max_body_bytes: int | None = None,
    max_image_pixels: int | None = None,
) -> None:
    """Serve MODEL on ``host:port`` (``/v1/chat/completions``, ``/v1/models``) until stopped;
    ``max_body_bytes`` / ``max_image_pixels`` default to ``eval.serve``'s limits."""
    require("fastapi")  # the [serve] extra: one line saying so when it is missing
    uvicorn = require("uvicorn")

    from stylevla.eval.serve import MAX_BODY_BYTES, MAX_IMAGE_PIXELS, create_app

    runner = runner_from_options(
        model, base_url, api_key_env, export_dir, max_tokens=max_tokens, device=device,
        dtype=dtype,
    )  # fmt: skip
    try:
        app = create_app(
            runner,
            model,
            max_body_bytes=max_body_bytes or MAX_BODY_BYTES,
            max_image_pixels=max_image_pixels or MAX_IMAGE_PIXELS,
        )
        uvicorn.run(app, host=host, port=int(port), log_level="info")
    finally:
        runner.close()
