"""Tiny, randomly initialised Qwen-VL checkpoints for offline tests and demos.

Design: a real ``Qwen2_5_VLForConditionalGeneration`` / ``Qwen2VLForConditionalGeneration`` /
``Qwen3VLForConditionalGeneration`` built from a config (2 text layers, hidden 64, a 2-block
vision tower of width 32; Qwen3-VL: patch 16, interleaved M-RoPE, one DeepStack merger) with a
byte-level BPE tokenizer trained locally with ``tokenizers`` on StyleVLA prompt/answer strings
plus the Qwen chat special tokens, the Qwen chat template and the PIL image processor (no
torchvision). ``build_tiny_qwen_vl`` saves model + processor to a folder that
``AutoProcessor`` / ``AutoModelForImageTextToText`` load like a hub checkpoint, so the runner and
trainer code paths are exercised end to end in seconds. Its outputs are garbage text.
The Qwen3-VL processor is ``Qwen3VLProcessor`` without its video processor (torchvision), see
``stylevla.vlm.no_video_processor_class``.
"""

from __future__ import annotations

import os
from pathlib import Path

#: Qwen chat / vision special tokens, in the order they get ids after the learned vocabulary.
SPECIAL_TOKENS: tuple[str, ...] = (
    "<|endoftext|>",
    "<|im_start|>",
    "<|im_end|>",
    "<|vision_start|>",
    "<|vision_end|>",
    "<|image_pad|>",
    "<|video_pad|>",
)

#: The Qwen2-VL chat template (images as ``<|vision_start|><|image_pad|><|vision_end|>``).
CHAT_TEMPLATE = (
    "{% set image_count = namespace(value=0) %}"
    "{% for message in messages %}"
    "{% if loop.first and message['role'] != 'system' %}"
    "<|im_start|>system\nYou are a helpful assistant.<|im_end|>\n{% endif %}"
    "<|im_start|>{{ message['role'] }}\n"
    "{% if message['content'] is string %}{{ message['content'] }}<|im_end|>\n"
    "{% else %}{% for content in message['content'] %}"
    "{% if content['type'] == 'image' or 'image' in content or 'image_url' in content %}"
    "{% set image_count.value = image_count.value + 1 %}"
    "<|vision_start|><|image_pad|><|vision_end|>"
    "{% elif 'text' in content %}{{ content['text'] }}{% endif %}"
    "{% endfor %}<|im_end|>\n{% endif %}"
    "{% endfor %}"
    "{% if add_generation_prompt %}<|im_start|>assistant\n{% endif %}"
)

ARCHS: tuple[str, ...] = ("qwen2_5_vl", "qwen2_vl", "qwen3_vl")


def _corpus() -> list[str]:
    """A few hundred strings in the shape of StyleVLA prompts and answers (tokenizer training)."""
    from stylevla.export.answer import format_answer
    from stylevla.export.prompts import DEFAULT_TEMPLATE, HELD_OUT_COMMANDS, STYLE_COMMANDS

    texts: list[str] = [str(v) for v in DEFAULT_TEMPLATE.to_dict().values()]
    for commands in (*STYLE_COMMANDS.values(), *HELD_OUT_COMMANDS.values()):
        texts.extend(commands)
    for k in range(200):
        v = 3.0 + 0.137 * k
        a = -1.0 + 0.01 * k
        rows = [
            [0.5 * i, v * 0.5 * i, 0.01 * k * i, v + a * 0.5 * i, a, 0.001 * k] for i in range(1, 7)
        ]
        texts.append(format_answer(rows))
        texts.append(f"-0.{k % 10}, {v:.2f}, {a:.2f}, {0.001 * k:.3f}, car, truck")
    texts.append("You are a helpful assistant. system user assistant")
    return texts


#: The Qwen2 / Qwen3 tokenizers' pre-tokenisation split (``tokenizer.json``): words, single
#: digits (numbers are one token per digit), punctuation runs, newlines, spaces.
QWEN2_SPLIT_PATTERN = (
    r"(?i:'s|'t|'re|'ve|'m|'ll|'d)|[^\r\n\p{L}\p{N}]?\p{L}+|\p{N}| ?[^\s\p{L}\p{N}]+[\r\n]*"
    r"|\s*[\r\n]+|\s+(?!\S)|\s+"
)


def _train_tokenizer(vocab_size: int, extra_texts: tuple[str, ...] = (), qwen_split: bool = False):
    """A byte-level BPE ``PreTrainedTokenizerFast`` with the Qwen special tokens, trained on
    ``_corpus()`` plus ``extra_texts``. ``qwen_split``: pre-tokenise like the real Qwen2/3
    tokenizer (``QWEN2_SPLIT_PATTERN``, one token per digit), so sequence lengths of numeric
    prompts come close to the real model's (memory benchmarks)."""
    from tokenizers import Regex, Tokenizer, decoders, models, pre_tokenizers, trainers
    from transformers import PreTrainedTokenizerFast

    tok = Tokenizer(models.BPE())
    if qwen_split:
        tok.pre_tokenizer = pre_tokenizers.Sequence(
            [
                pre_tokenizers.Split(Regex(QWEN2_SPLIT_PATTERN), behavior="isolated"),
                pre_tokenizers.ByteLevel(add_prefix_space=False, use_regex=False),
            ]
        )
    else:
        tok.pre_tokenizer = pre_tokenizers.ByteLevel(add_prefix_space=False)
    tok.decoder = decoders.ByteLevel()
    trainer = trainers.BpeTrainer(
        vocab_size=vocab_size,
        special_tokens=list(SPECIAL_TOKENS),
        initial_alphabet=pre_tokenizers.ByteLevel.alphabet(),
        show_progress=False,
    )
    tok.train_from_iterator([*_corpus(), *extra_texts], trainer=trainer)
    return PreTrainedTokenizerFast(
        tokenizer_object=tok,
        eos_token="<|im_end|>",
        pad_token="<|endoftext|>",
        additional_special_tokens=list(SPECIAL_TOKENS[1:]),
        chat_template=CHAT_TEMPLATE,
    )


def _processor(arch: str, tokenizer, image_processor):
    """The arch's processor without a video processor (that one needs torchvision)."""
    from stylevla.vlm import no_video_processor_class

    cls = no_video_processor_class(arch)
    return cls(image_processor=image_processor, tokenizer=tokenizer, chat_template=CHAT_TEMPLATE)


def _model_classes(arch: str) -> tuple[type, type]:
    """``(Config, ForConditionalGeneration)`` of ``arch``."""
    import transformers

    names = {
        "qwen2_vl": ("Qwen2VLConfig", "Qwen2VLForConditionalGeneration"),
        "qwen2_5_vl": ("Qwen2_5_VLConfig", "Qwen2_5_VLForConditionalGeneration"),
        "qwen3_vl": ("Qwen3VLConfig", "Qwen3VLForConditionalGeneration"),
    }
    if arch not in names:
        raise ValueError(f"arch must be one of {', '.join(ARCHS)}, got {arch!r}")
    config_name, model_name = names[arch]
    return getattr(transformers, config_name), getattr(transformers, model_name)


def qwen_image_processor(patch_size: int, min_pixels: int, max_pixels: int, **kwargs):
    """The Qwen-VL PIL image processor (no torchvision): ``patch_size``, 2×2 merge, images
    resized to ``min_pixels`` … ``max_pixels`` (multiples of 2·``patch_size`` per side)."""
    from transformers.models.qwen2_vl.image_processing_pil_qwen2_vl import (
        Qwen2VLImageProcessorPil,
    )

    return Qwen2VLImageProcessorPil(
        size={"shortest_edge": int(min_pixels), "longest_edge": int(max_pixels)},
        patch_size=patch_size,
        temporal_patch_size=2,
        merge_size=2,
        **kwargs,
    )


def save_random_vl(
    out_dir: str | os.PathLike[str],
    arch: str,
    text_config: dict,
    vision_config: dict,
    tokenizer,
    image_processor,
    *,
    seed: int = 0,
    device: str | None = None,
    dtype=None,
) -> Path:
    """Write a randomly initialised ``arch`` VLM built from ``text_config`` / ``vision_config``
    (transformers field names) with ``tokenizer`` and ``image_processor`` to ``out_dir``.

    The special-token ids of the config (image / video / vision start / end, bos / eos / pad)
    are set from ``tokenizer``; ``text_config["vocab_size"]`` may exceed the tokenizer (a real
    model's embedding size). ``device`` / ``dtype``: where and in which precision the weights
    are initialised (e.g. ``"cuda"``, ``torch.bfloat16`` for a real-size model)."""
    import torch

    Config, Model = _model_classes(arch)
    ids = {t: tokenizer.convert_tokens_to_ids(t) for t in SPECIAL_TOKENS}
    text = {
        "vocab_size": len(tokenizer),
        **text_config,
        "bos_token_id": ids["<|endoftext|>"],
        "eos_token_id": ids["<|im_end|>"],
        "pad_token_id": ids["<|endoftext|>"],
    }
    if text["vocab_size"] < len(tokenizer):
        raise ValueError(f"vocab_size {text['vocab_size']} < tokenizer size {len(tokenizer)}")
    config = Config(
        text_config=text,
        vision_config=dict(vision_config),
        image_token_id=ids["<|image_pad|>"],
        video_token_id=ids["<|video_pad|>"],
        vision_start_token_id=ids["<|vision_start|>"],
        vision_end_token_id=ids["<|vision_end|>"],
        tie_word_embeddings=bool(text.get("tie_word_embeddings", True)),
    )
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    torch.manual_seed(seed)
    if device is None and dtype is None:
        model = Model(config)
    else:
        with torch.device(device or "cpu"):
            model = Model._from_config(config, dtype=dtype)
    model.eval()
    model.generation_config.eos_token_id = ids["<|im_end|>"]
    model.generation_config.pad_token_id = ids["<|endoftext|>"]
    model.save_pretrained(out)
    del model
    _processor(arch, tokenizer, image_processor).save_pretrained(out)
    return out


def build_tiny_qwen_vl(
    out_dir: str | os.PathLike[str], arch: str = "qwen2_5_vl", seed: int = 0, vocab_size: int = 600
) -> Path:
    """Write a tiny random ``arch`` VLM (model, tokenizer, image processor, chat template) to
    ``out_dir`` and return it; loadable with ``AutoProcessor`` / ``AutoModelForImageTextToText``.

    Images are resized to at most 56×56·4 pixels (Qwen3-VL: 64×64·4, its patch is 16), so one
    image is only a few tokens."""
    if arch not in ARCHS:
        raise ValueError(f"arch must be one of {', '.join(ARCHS)}, got {arch!r}")
    tokenizer = _train_tokenizer(vocab_size)
    hidden, heads = 64, 4
    text = {
        "vocab_size": len(tokenizer),
        "hidden_size": hidden,
        "intermediate_size": 128,
        "num_hidden_layers": 2,
        "num_attention_heads": heads,
        "num_key_value_heads": 2,
        "max_position_embeddings": 4096,
        "rope_parameters": {
            "rope_type": "default",
            "rope_theta": 10000.0,
            "mrope_section": [2, 3, 3],  # sums to head_dim / 2 = 8
        },
        "tie_word_embeddings": True,
    }
    patch = 16 if arch == "qwen3_vl" else 14
    vision = {"depth": 2, "num_heads": 2, "in_channels": 3, "patch_size": patch}
    vision["spatial_merge_size"] = 2
    vision["temporal_patch_size"] = 2
    if arch == "qwen3_vl":
        # head_dim must be explicit (the config's default is 128); M-RoPE is interleaved, its
        # T/H/W sections sum to head_dim / 2 = 8
        text["head_dim"] = hidden // heads
        text["rope_parameters"] = {
            "rope_type": "default",
            "rope_theta": 10000.0,
            "mrope_section": [4, 2, 2],
            "mrope_interleaved": True,
        }
        vision.update(
            hidden_size=32,
            intermediate_size=64,
            out_hidden_size=hidden,
            num_position_embeddings=64,  # an 8×8 learned grid, interpolated to each image
            deepstack_visual_indexes=[0],  # one DeepStack merger feeding text layer 0
        )
    elif arch == "qwen2_5_vl":
        vision.update(
            hidden_size=32,
            intermediate_size=64,
            out_hidden_size=hidden,
            window_size=56,
            fullatt_block_indexes=[1],
        )
    else:
        vision.update(embed_dim=32, mlp_ratio=2, hidden_size=hidden)
    side = 2 * patch  # one merged (2×2 patches) image token
    extra = {"image_mean": [0.5] * 3, "image_std": [0.5] * 3} if arch == "qwen3_vl" else {}
    image_processor = qwen_image_processor(patch, side * side * 4, side * side * 16, **extra)
    return save_random_vl(out_dir, arch, text, vision, tokenizer, image_processor, seed=seed)
