"""The frozen sentence encoder: offline for its load only."""

from __future__ import annotations

import os
import subprocess
import sys


def test_loading_the_encoder_leaves_the_process_hub_settings_alone():
    code = (
        "import os\n"
        "from stylevla.compact.text import CommandEncoder\n"
        "v = CommandEncoder().encode(['Drive in Comfort mode.'])\n"
        "assert v.shape == (1, 384), v.shape\n"
        "print(os.environ.get('HF_HUB_OFFLINE'), os.environ.get('TRANSFORMERS_OFFLINE'))\n"
    )
    env = {
        k: v for k, v in os.environ.items() if k not in ("HF_HUB_OFFLINE", "TRANSFORMERS_OFFLINE")
    }
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["None", "None"]
