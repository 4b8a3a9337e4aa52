"""The training tests' small BEV export, shared with the ablation test."""

from ..train.conftest import small_bev_export  # noqa: F401
