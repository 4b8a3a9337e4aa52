"""The runner's traced answer path: it must answer exactly what the eager model answers; and it
refuses frames of a view it was not trained on."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from stylevla.compact.model import CompactModelConfig, CompactVLA
from stylevla.compact.runner import _frozen_policy
from stylevla.compact.train import predict_physical
from stylevla.train.data import Normalizer


@pytest.mark.parametrize("image_size", [96, 40])  # 40: a 3 × 3 map, not the default 6 × 6
def test_the_frozen_policy_answers_as_the_eager_model_at_any_batch_size(image_size):
    torch.manual_seed(0)
    model = CompactVLA(CompactModelConfig(image_size=image_size)).eval()
    with torch.no_grad():  # a gate that fires on some samples and not on others
        for p in model.gate.parameters():
            p.normal_(0.0, 0.5)
    fused = model.fused_for_inference()
    rng = np.random.default_rng(0)
    norm = Normalizer(rng.normal(size=(6, 5)), rng.uniform(0.5, 1.5, size=(6, 5)))
    policy = _frozen_policy(fused, norm)
    assert isinstance(policy, torch.jit.ScriptModule)  # traced, not the eager fallback
    for batch in (1, 7, 64):
        inputs = (
            torch.randint(0, 256, (batch, 3, image_size, image_size), dtype=torch.uint8),
            torch.randn(batch, 384),
            3.0 * torch.randn(batch, model.config.state_dim),
            15.0 * torch.rand(batch),
            0.1 * torch.randn(batch),
        )
        with torch.inference_mode():
            eager = predict_physical(fused, norm, *inputs)
            traced = policy(*inputs)
        assert traced.shape == (batch, 6, 5)
        assert torch.allclose(traced, eager, atol=1e-4, rtol=1e-5)
        if batch == 64:  # the cruise profile is taken where the gate fires, in both
            assert torch.equal(traced[..., 3] == 0, eager[..., 3] == 0)
            assert 0 < int((eager[..., 3] == 0).all(-1).sum()) < batch


def test_a_model_is_refused_an_export_of_the_other_view(
    compact_run, compact_export, compact_fpv_export
):
    """A BEV model shown FPV frames would answer without error and wrongly: the runner knows its
    view (saved with the model) and refuses an export of the other one, by name."""
    from stylevla.eval.runners import make_runner

    runner = make_runner(f"compact:{compact_run}", export_dir=compact_export)
    assert runner.view == "bev" and runner.settings["view"] == "bev"
    with pytest.raises(ValueError, match=r"trained on BEV frames but the export .* FPV frames"):
        make_runner(f"compact:{compact_run}", export_dir=compact_fpv_export)
