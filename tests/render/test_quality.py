"""Automatic frame checks: black, blank, nearly uniform frames and an ego spawned off the road."""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
import pytest

from stylevla.render.quality import (
    RoadSurface,
    check_frame,
    ego_off_road,
    frame_problem,
)
from stylevla.render.scene import scene_from_state
from stylevla.scenarios.load import load_episodes

from ..conftest import write_straight_road


def _street_frame(h: int = 450, w: int = 800, seed: int = 0) -> np.ndarray:
    """A simple road scene: sky gradient, grass, a road in perspective, markings, a car."""
    rng = np.random.default_rng(seed)
    img = np.zeros((h, w, 3), np.uint8)
    sky = np.linspace(235, 150, h // 2)[:, None]
    img[: h // 2] = np.stack([sky * 0.55, sky * 0.75, sky], axis=2).astype(np.uint8)
    img[h // 2 :] = (60, 120, 50)
    road = np.array([[w * 0.46, h / 2], [w * 0.54, h / 2], [w * 0.95, h], [w * 0.05, h]], np.int32)
    cv2.fillPoly(img, [road], (90, 90, 95))
    for y in range(h // 2 + 10, h, 40):
        cv2.line(img, (w // 2, y), (w // 2, y + 18), (240, 240, 240), 3)
    cv2.rectangle(img, (w // 2 + 30, h // 2 + 40), (w // 2 + 110, h // 2 + 95), (180, 30, 30), -1)
    noise = rng.integers(-6, 7, img.shape)
    return np.clip(img.astype(int) + noise, 0, 255).astype(np.uint8)


def test_black_frame_is_rejected():
    assert frame_problem(np.zeros((450, 800, 3), np.uint8)) == "black"
    dark = np.random.default_rng(0).integers(0, 6, (450, 800, 3)).astype(np.uint8)
    assert frame_problem(dark) == "black"


def test_flat_frames_are_rejected():
    assert frame_problem(np.full((450, 800, 3), 128, np.uint8)) == "blank"
    assert frame_problem(np.full((300, 300), 255, np.uint8)) == "blank"
    grey = np.full((450, 800, 3), 128, np.uint8)
    grey += np.random.default_rng(1).integers(0, 2, grey.shape).astype(np.uint8)
    assert frame_problem(grey) == "nearly uniform"
    two = np.full((450, 800, 3), 40, np.uint8)
    two[:225] = (200, 200, 200)  # sky over a void: high spread but two colours
    assert frame_problem(two) == "nearly uniform"


def test_real_looking_frames_are_accepted():
    assert frame_problem(_street_frame()) is None
    rgba = np.dstack([_street_frame(seed=2), np.full((450, 800), 255, np.uint8)])
    assert frame_problem(rgba) is None
    assert frame_problem(_street_frame().astype(np.float32) / 255.0) is None
    noise = np.random.default_rng(3).integers(0, 256, (240, 320, 3)).astype(np.uint8)
    assert frame_problem(noise) is None


@pytest.fixture(scope="module")
def straight_episode(tmp_path_factory):
    path = write_straight_road(tmp_path_factory.mktemp("road") / "road.xml")
    return load_episodes(path)[0][0]


def test_off_road_ego_is_rejected(straight_episode):
    ep = straight_episode
    on = scene_from_state(ep, ep.initial)
    assert not ego_off_road(on)
    beside = dataclasses.replace(ep.initial, y=ep.initial.y + 30.0)
    off = scene_from_state(ep, beside)
    assert ego_off_road(off)
    frame = _street_frame()
    assert check_frame(frame, on) is None
    assert check_frame(frame, off) == "off_road"
    assert check_frame(np.zeros_like(frame), off) == "black"  # pixels are checked first
    assert check_frame(frame) is None


def test_margin_tolerates_a_grazing_ego(straight_episode):
    ep = straight_episode
    # the road spans y in [-1.75, 5.25]; 0.3 m past the right edge is within the margin
    grazing = scene_from_state(ep, dataclasses.replace(ep.initial, y=-1.75 - 0.3))
    assert not ego_off_road(grazing, margin_m=0.5)
    assert ego_off_road(grazing, margin_m=0.1)


def test_road_surface_is_cached_per_network(straight_episode):
    net = straight_episode.scenario.lanelet_network
    a = RoadSurface.for_network(net)
    assert RoadSurface.for_network(net) is a
    assert a.contains(10.0, 0.0) and not a.contains(10.0, 30.0)
    assert float(a.distance(10.0, 30.0)) == pytest.approx(30.0 - 5.25, abs=1e-6)
