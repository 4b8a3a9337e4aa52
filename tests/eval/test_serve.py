"""``stylevla serve`` against hostile requests, over real HTTP: a body limit, deeply nested JSON,
images above the pixel cap and decompression bombs get a 4xx with a message (never a bare 500),
and memory stays flat while huge-pixel PNGs keep coming."""

from __future__ import annotations

import base64
import json
import struct
import threading
import time
import zlib
from pathlib import Path

import httpx
import pytest

from stylevla.eval.runners import make_runner
from stylevla.eval.runners.base import decode_data_url
from stylevla.eval.serve import create_app

from ..serving import LocalServer

SPEC = "baseline:constant-velocity"


@pytest.fixture(scope="module")
def prompt(tmp_path_factory) -> str:
    """The prompt of a real exported sample."""
    from stylevla.eval.samples import load_samples
    from stylevla.export.llava import export_dataset

    from ..export.conftest import build_export_data

    root = tmp_path_factory.mktemp("serve_export")
    build_export_data(root / "data", n_scenarios=1, steps=1)
    export_dataset(root / "data", root / "export", horizon=3.0, include_all=True, ratios=(0, 0, 1))
    return load_samples(root / "export", "test")[0].prompt


def png_bytes(width: int, height: int, idat: bytes | None = None) -> bytes:
    """A real RGB PNG of ``width`` × ``height`` black pixels, compressed row by row (no image is
    ever held in memory); ``idat`` replaces the pixel data (a header-only 'bomb')."""

    def chunk(kind: bytes, data: bytes) -> bytes:
        return (
            struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))
        )

    if idat is None:
        comp = zlib.compressobj(9)
        row = bytes(1 + 3 * width)  # filter byte 0 + black pixels
        parts = [comp.compress(row) for _ in range(height)]
        idat = b"".join(parts) + comp.flush()
    ihdr = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", idat) + chunk(b"IEND", b"")


def data_url(png: bytes) -> str:
    return "data:image/png;base64," + base64.b64encode(png).decode("ascii")


def chat_body(url: str | None = None, prompt: str = "Where next?") -> dict:
    content: list[dict] = [{"type": "text", "text": prompt}]
    if url is not None:
        content.insert(0, {"type": "image_url", "image_url": {"url": url}})
    return {"messages": [{"role": "user", "content": content}]}  # no model: the one served


@pytest.fixture(scope="module")
def server():
    app = create_app(make_runner(SPEC), SPEC, max_body_bytes=1_000_000, max_image_pixels=1_000_000)
    with LocalServer(app) as url:
        yield url


def _error(res: httpx.Response, status: int, words: str) -> str:
    assert res.status_code == status, (res.status_code, res.text[:300])
    message = res.json()["error"]["message"]
    assert words in message, message
    return message


def test_a_small_image_is_still_served(server, prompt):
    body = chat_body(data_url(png_bytes(64, 48)), prompt)
    res = httpx.post(f"{server}/chat/completions", json=body)
    assert res.status_code == 200, res.text
    assert json.loads(res.json()["choices"][0]["message"]["content"])["states"]


def test_body_over_the_limit_is_refused(server):
    body = json.dumps(chat_body()).encode()
    big = body[:-1] + b', "pad": "' + b"x" * 1_200_000 + b'"}'
    _error(httpx.post(f"{server}/chat/completions", content=big), 413, "limit")

    def chunks():  # no Content-Length: the limit counts the bytes as they arrive
        yield big[:500_000]
        yield big[500_000:]

    _error(httpx.post(f"{server}/chat/completions", content=chunks()), 413, "limit")


@pytest.mark.parametrize("depth", [100_000, 200])
def test_deeply_nested_json_is_a_400(server, depth):
    body = '{"messages": ' + "[" * depth + "]" * depth + "}"
    _error(httpx.post(f"{server}/chat/completions", content=body), 400, "nested")


def test_image_above_the_pixel_cap_is_a_400_before_decoding(server):
    url = data_url(png_bytes(2000, 1000))  # 2 MP > the 1 MP cap
    message = _error(httpx.post(f"{server}/chat/completions", json=chat_body(url)), 400, "pixels")
    assert "2000" in message and "1000" in message


def test_decompression_bomb_is_a_400(server):
    bomb = png_bytes(30_000, 30_000, idat=zlib.compress(b"\0" * 100))  # 900 MP in the header
    _error(httpx.post(f"{server}/chat/completions", json=chat_body(data_url(bomb))), 400, "pixels")
    with pytest.raises(ValueError, match="pixels"):
        decode_data_url(data_url(bomb))  # the default cap holds in-process too


def test_broken_image_is_a_400(server):
    url = "data:image/png;base64," + base64.b64encode(b"\x89PNG not really").decode()
    _error(httpx.post(f"{server}/chat/completions", json=chat_body(url)), 400, "image")


def _rss_mb() -> float:
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * 4096 / 2**20


@pytest.fixture(scope="module")
def tiny_vlm(tmp_path_factory) -> Path:
    from stylevla.train.tiny import build_tiny_qwen_vl

    return build_tiny_qwen_vl(tmp_path_factory.mktemp("serve_tiny") / "qwen2_5_vl")


def test_memory_stays_flat_over_200_huge_pixel_pngs(tiny_vlm):
    """A runner that decodes images (a tiny real VLM) behind a 1 MP cap: 200 PNGs of 4000 × 4000
    (48 MB each if decoded, 60 KB on the wire) are refused from their header, and the process's
    resident memory, sampled every 2 ms, never grows by the size of one decoded image."""
    runner = make_runner(f"hf:{tiny_vlm}", max_new_tokens=2)
    url = data_url(png_bytes(4000, 4000))
    peak = {"mb": 0.0, "run": True}

    def sample() -> None:
        while peak["run"]:
            peak["mb"] = max(peak["mb"], _rss_mb())
            time.sleep(0.002)

    app = create_app(runner, "tiny", max_image_pixels=1_000_000)
    with LocalServer(app) as base, httpx.Client(timeout=30) as client:
        for _ in range(5):  # warm up the server's code paths
            client.post(f"{base}/chat/completions", json=chat_body(url))
        before = _rss_mb()
        thread = threading.Thread(target=sample, daemon=True)
        thread.start()
        statuses = [
            client.post(f"{base}/chat/completions", json=chat_body(url)).status_code
            for _ in range(200)
        ]
        peak["run"] = False
        thread.join()
        after = _rss_mb()
    assert statuses == [400] * 200
    assert peak["mb"] - before < 30, (before, peak["mb"], after)
    assert after - before < 20, (before, after)


def test_serve_command_takes_the_limits_as_options():
    """``stylevla serve --max-body-mb --max-image-mp`` as a user starts it."""
    import subprocess
    import sys

    from ..serving import free_port

    port = free_port()
    cmd = [sys.executable, "-m", "stylevla", "serve", "--model", SPEC, "--port", str(port),
           "--max-body-mb", "0.1", "--max-image-mp", "0.5"]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        url = f"http://127.0.0.1:{port}/v1"
        deadline = time.monotonic() + 60
        while True:
            try:
                httpx.get(f"{url}/models", timeout=1)
                break
            except httpx.TransportError:
                assert time.monotonic() < deadline and proc.poll() is None, "serve did not start"
                time.sleep(0.2)
        body = {"messages": [{"role": "user", "content": "x" * 200_000}]}
        _error(httpx.post(f"{url}/chat/completions", json=body), 413, "104,857 bytes")
        big = chat_body(data_url(png_bytes(1000, 1000)))  # 1 MP > 0.5 MP
        _error(httpx.post(f"{url}/chat/completions", json=big), 400, "500,000 pixels")
    finally:
        proc.terminate()
        proc.wait(timeout=20)
