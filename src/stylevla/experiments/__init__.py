"""Workflows that combine stages: training any configured model (``runs``: the VLM trainer or
the compact model) and the loss/data ablation (``ablate``: train, evaluate, compare). They sit
above ``train``, ``compact`` and ``eval``, so those packages never import each other for them."""
