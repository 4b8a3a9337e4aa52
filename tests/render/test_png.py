"""PNG writer: lossless round trip through two decoders, valid chunks, compression, bad input."""

from __future__ import annotations

import io

import cv2
import numpy as np
import pytest
from PIL import Image

from stylevla.render.bev import render_bev
from stylevla.render.png import encode_png
from stylevla.render.scene import scene_from_state
from stylevla.scenarios.load import load_episodes

from ..conftest import write_straight_road


def test_encode_png_roundtrip_of_a_frame(tmp_path):
    ep = load_episodes(write_straight_road(tmp_path / "road.xml"))[0][0]
    img = render_bev(scene_from_state(ep, ep.initial))
    data = encode_png(img)
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    back = cv2.cvtColor(
        cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB
    )
    assert np.array_equal(back, img)
    assert len(data) < img.nbytes / 5  # flat-coloured renders compress well even at level 1
    Image.open(io.BytesIO(data)).verify()  # chunk CRCs and structure


@pytest.mark.parametrize("shape", [(7, 13, 3), (450, 800, 3)])
def test_encode_png_any_size_lossless(shape):
    img = np.random.default_rng(0).integers(0, 256, shape, dtype=np.uint8)
    assert np.array_equal(np.asarray(Image.open(io.BytesIO(encode_png(img)))), img)


@pytest.mark.parametrize(
    "bad",
    [np.zeros((4, 4), np.uint8), np.zeros((4, 4, 4), np.uint8), np.zeros((4, 4, 3), np.float32)],
)
def test_encode_png_refuses_other_images(bad):
    with pytest.raises(ValueError, match="uint8 RGB"):
        encode_png(bad)
