"""Constants that several stages share and that belong to no single stage's contract.

Design: the data contract's own constants (schema, horizons, the style table) live with their
contract (``dataset.instance``, ``styles``); file names live with the module that writes the file.
What is here is used across stages and must have one value: the env var of the API key, and the
ego vehicle's footprint (the planner's vehicle parameters, which the renderers draw and the
generator places). This module imports nothing, so the CLI can read it without loading a stage.
"""

from __future__ import annotations

#: Env var that holds the API key of ``openai:`` models unless told otherwise (never written).
DEFAULT_API_KEY_ENV = "OPENAI_API_KEY"
