"""Training data: normaliser, LLaVA trajectory dataset and the Qwen-VL collator's labels."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from PIL import Image

from stylevla.export.answer import answer_states, parse_answer_strict
from stylevla.export.llava import export_dataset
from stylevla.train.data import (
    IGNORE_INDEX,
    NORMALIZER_NAME,
    TRAINER_ARGS_REQUIRED,
    LlavaTrajectoryDataset,
    Normalizer,
    TrajectoryCollator,
    fit_normalizer,
    model_inputs,
    num_items_in_batch,
    resize_longest,
)

from ..export.conftest import build_export_data

HORIZON = 3.0


@pytest.fixture(scope="module")
def export(tmp_path_factory):
    """(EXPORT_DIR, rows by instance id) of a small BEV export."""
    data = build_export_data(tmp_path_factory.mktemp("train_data"), n_scenarios=4)
    out = tmp_path_factory.mktemp("train_export")
    export_dataset(data.data_dir, out, view="bev", horizon=HORIZON)
    return out, data.rows


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """(model, processor) of a tiny random Qwen2.5-VL."""
    from transformers import AutoModelForImageTextToText

    from stylevla.train.tiny import build_tiny_qwen_vl
    from stylevla.vlm import load_vl_processor

    path = build_tiny_qwen_vl(tmp_path_factory.mktemp("tiny_vl"))
    model = AutoModelForImageTextToText.from_pretrained(path).eval()
    return model, load_vl_processor(path)


@pytest.fixture(scope="module")
def dataset(export):
    out, _ = export
    return LlavaTrajectoryDataset(out, "train", normalizer=fit_normalizer(out, "train"))


# --------------------------------------------------------------------------- normaliser
def test_normalizer_round_trip_numpy_torch_and_file(tmp_path):
    rng = np.random.default_rng(0)
    states = rng.normal([10, 0.5, 8, 0.1, 0.01], [5, 1, 2, 0.5, 0.02], size=(50, 6, 5))
    states[:, :, 4] = 0.25  # a constant component: std floored, no division by zero
    norm = Normalizer().fit(states)
    z = norm.normalize(states)
    assert z.shape == states.shape and np.all(np.isfinite(z))
    assert np.allclose(z[:, :, :4].mean(axis=0), 0.0, atol=1e-9)
    assert np.allclose(z[:, :, :4].std(axis=0), 1.0, atol=1e-9)
    assert np.allclose(norm.denormalize(z), states)

    t = torch.tensor(states, dtype=torch.float32, requires_grad=True)
    zt = norm.normalize(t)
    assert zt.dtype == torch.float32 and torch.allclose(zt.double(), torch.tensor(z), atol=1e-4)
    back = norm.denormalize(zt)
    assert torch.allclose(back, t, atol=1e-4)
    back.sum().backward()
    assert t.grad is not None

    pooled = Normalizer(per_step=False).fit(states)
    assert pooled.mean.shape == (5,) and norm.mean.shape == (6, 5)

    path = norm.save(tmp_path)
    assert path.name == NORMALIZER_NAME
    loaded = Normalizer.load(path)
    assert np.allclose(loaded.mean, norm.mean) and np.allclose(loaded.std, norm.std)
    assert np.allclose(loaded.normalize(states), z)
    with pytest.raises(RuntimeError):
        Normalizer().normalize(states)
    with pytest.raises(ValueError):
        Normalizer().fit(states[0])


# --------------------------------------------------------------------------- dataset
def test_dataset_items_and_targets(export, dataset):
    out, rows = export
    assert len(dataset) > 2
    assert len(LlavaTrajectoryDataset(out, "train", limit=2)) == 2
    for i in range(len(dataset)):
        item = dataset[i]
        row = rows[item["id"]]
        assert item["style"] == row["style"]
        assert isinstance(item["image"], Image.Image) and item["image"].mode == "RGB"
        user, assistant = item["messages"]
        assert user["role"] == "user" and user["content"][0] == {"type": "image"}
        assert "<image>" not in user["content"][1]["text"]
        assert assistant["content"][0]["text"] == item["answer"]
        assert item["target"].dtype == np.float32 and item["target"].shape == (6, 5)
        assert item["current"].dtype == np.float32 and item["current"].shape == (5,)
        expected = answer_states(row, HORIZON)
        assert np.allclose(dataset.normalizer.normalize(expected), item["target"], atol=1e-5)
        restored = dataset.normalizer.denormalize(item["target"])
        assert np.allclose(restored, parse_answer_strict(item["answer"]), atol=1e-4)
        assert np.allclose(restored, expected, atol=1e-4)
        assert item["current"][2] == pytest.approx(row["ego_history"][-1][3], abs=1e-5)
    raw = LlavaTrajectoryDataset(out, "train")[0]  # no normaliser: physical targets
    assert np.allclose(raw["target"], parse_answer_strict(raw["answer"]), atol=1e-5)
    assert TRAINER_ARGS_REQUIRED == {"remove_unused_columns": False}


# --------------------------------------------------------------------------- collator
def _batch(tiny, dataset, n=2, **kwargs):
    _, processor = tiny
    items = [dataset[i] for i in range(n)]
    return items, TrajectoryCollator(processor, **kwargs)(items)


def test_labels_are_exactly_the_response(tiny, dataset):
    _, processor = tiny
    tok = processor.tokenizer
    tok.padding_side = "left"  # the collator pads on the right whatever the tokenizer says
    items, batch = _batch(tiny, dataset, n=3)
    assert tok.padding_side == "left"
    tok.padding_side = "right"
    ids, labels, mask = batch["input_ids"], batch["labels"], batch["response_mask"]
    assert labels.shape == ids.shape == mask.shape and mask.dtype == torch.bool
    assert torch.equal(mask, labels != IGNORE_INDEX)
    assert torch.equal(labels[mask], ids[mask])
    image_id = tok.convert_tokens_to_ids("<|image_pad|>")
    assert (ids == image_id).any() and not (labels == image_id).any()
    lengths = batch["attention_mask"].sum(dim=1)
    assert lengths.min() < ids.shape[1]  # answers differ in length: someone is padded
    for i, item in enumerate(items):
        n = int(lengths[i])
        assert batch["attention_mask"][i, :n].all() and not batch["attention_mask"][i, n:].any()
        kept = labels[i][labels[i] != IGNORE_INDEX].tolist()
        assert tok.decode(kept, skip_special_tokens=False) == item["answer"] + "<|im_end|>"
        assert tok.decode(kept, skip_special_tokens=True) == item["answer"]
        positions = mask[i].nonzero().flatten()  # one contiguous span before the trailing "\n"
        assert positions.tolist() == list(range(int(positions[0]), int(positions[-1]) + 1))
        assert int(positions[-1]) == n - 2
        prompt = tok.decode(ids[i, : int(positions[0])], skip_special_tokens=False)
        assert prompt.endswith("<|im_start|>assistant\n") and "<|image_pad|>" in prompt
    assert num_items_in_batch(labels) == int(mask[:, 1:].sum()) == int(mask.sum())
    assert batch["targets"].shape == (3, 6, 5) and batch["targets"].dtype == torch.float32
    assert torch.allclose(batch["targets"][1], torch.from_numpy(items[1]["target"]))
    assert batch["current"].shape == (3, 5)


def test_forward_pass_on_collated_batch(tiny, dataset):
    model, _ = tiny
    _, batch = _batch(tiny, dataset, n=2)
    with torch.no_grad():
        out = model(**model_inputs(batch))
    assert out.logits.shape[:2] == batch["labels"].shape
    assert out.logits.shape[2] == model.config.get_text_config().vocab_size
    assert torch.isfinite(out.loss)


def test_image_resizing_respects_limit(tiny, dataset):
    big = Image.new("RGB", (1000, 500), (10, 20, 30))
    small = resize_longest(big, 112)
    assert small.size == (112, 56)
    assert resize_longest(small, 448) is small and resize_longest(big, None) is big
    item = dict(dataset[0], image=big)
    _, processor = tiny
    batch = TrajectoryCollator(processor, max_image_size=112)([item])
    assert batch["image_grid_thw"].tolist() == [[1, 4, 8]]  # 56/14 × 112/14 patches
    assert int(batch["image_grid_thw"].prod(dim=1).sum()) == batch["pixel_values"].shape[0]


def test_max_length_cuts_the_response(tiny, dataset):
    _, full = _batch(tiny, dataset, n=2)
    start = max(int(row.nonzero()[0]) for row in full["response_mask"])
    limit = start + 5
    assert limit < full["input_ids"].shape[1]
    _, cut = _batch(tiny, dataset, n=2, max_length=limit)
    assert cut["input_ids"].shape[1] == limit
    assert torch.equal(cut["labels"], full["labels"][:, :limit])
    with pytest.raises(ValueError, match="no response token"):
        _batch(tiny, dataset, n=2, max_length=start - 1)


class _OffByOne:
    """A tokenizer whose plain calls give one token too many (forces the collator to measure
    the prompts with the processor instead)."""

    def __init__(self, tok):
        object.__setattr__(self, "tok", tok)

    def __call__(self, *args, **kwargs):
        out = self.tok(*args, **kwargs)
        return {"input_ids": [0, *out["input_ids"]]}

    def __getattr__(self, name):
        return getattr(self.tok, name)

    def __setattr__(self, name, value):
        setattr(self.tok, name, value)


def test_prompt_length_fallback_gives_the_same_labels(tiny, dataset):
    _, processor = tiny
    items, batch = _batch(tiny, dataset, n=2)
    collator = TrajectoryCollator(processor)
    collator.tokenizer = _OffByOne(processor.tokenizer)
    assert torch.equal(collator(items)["labels"], batch["labels"])
