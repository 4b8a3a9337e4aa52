"""``stylevla serve``: any runner behind an OpenAI-compatible chat endpoint.

Design: a small FastAPI app with ``POST /v1/chat/completions`` (non-streaming; the response has
the OpenAI schema: id, object ``chat.completion``, created, model, choices[0].message.content,
usage) and ``GET /v1/models``. The request's messages go to ``Runner.predict_messages`` (image as
a base64 data-URL content part; remote image URLs are refused); sampling fields of the request
are ignored: the runner's own settings decide (greedy for local models). Usage token counts are
not measured and reported as 0. Errors use OpenAI's error body (400 for a request the runner
cannot answer, 404 for an unknown model, 500 otherwise). Bound to 127.0.0.1 unless told otherwise;
``baseline:ground-truth`` needs ``export_dir`` to look served prompts up.

Hostile requests cost little and get a 4xx with a message: the body is read up to
``max_body_bytes`` (413 beyond it, by Content-Length or counted as it arrives); JSON that is not
JSON or is nested deeper than ``MAX_JSON_DEPTH`` is a 400 (never a ``RecursionError``); every
image's pixel count is read from its header before the runner sees the request, and one above
``max_image_pixels`` or a decompression bomb is a 400, so no oversized image is ever decoded.
"""

from __future__ import annotations

import json
import time
import uuid
from typing import Any

from fastapi import FastAPI, Request
from fastapi.responses import JSONResponse
from starlette.concurrency import run_in_threadpool

from stylevla.eval.runners.base import MAX_IMAGE_PIXELS, Runner, data_url_image_size

#: Default request body limit (bytes): a 448 × 448 render is ~50 KB, a 1280 × 720 one ~2 MB.
MAX_BODY_BYTES = 8 * 2**20
#: Deepest nesting of lists/objects a request may have (a chat request needs about 6).
MAX_JSON_DEPTH = 32


class _Refused(Exception):
    """A request refused before it reaches the runner (status and message for the client)."""

    def __init__(self, status: int, message: str) -> None:
        super().__init__(message)
        self.status = status
        self.message = message


async def _read_body(request: Request, limit: int) -> bytes:
    """The request body, at most ``limit`` bytes (``_Refused`` 413 beyond it)."""
    too_large = _Refused(
        413, f"the request body is larger than the server's limit of {limit:,} bytes"
    )
    declared = request.headers.get("content-length", "")
    if declared.isdigit() and int(declared) > limit:
        raise too_large
    chunks, size = [], 0
    async for chunk in request.stream():
        size += len(chunk)
        if size > limit:
            raise too_large
        chunks.append(chunk)
    return b"".join(chunks)


def _parse_json(body: bytes) -> Any:
    """The decoded body; ``_Refused`` 400 for non-JSON or nesting beyond ``MAX_JSON_DEPTH``."""
    try:
        value = json.loads(body)
    except RecursionError:
        raise _Refused(400, "the request body is nested too deeply") from None
    except ValueError:
        raise _Refused(400, "the request body is not JSON") from None
    stack = [(value, 1)]
    while stack:
        item, depth = stack.pop()
        if isinstance(item, dict | list):
            if depth > MAX_JSON_DEPTH:
                raise _Refused(400, f"the request body is nested too deeply (> {MAX_JSON_DEPTH})")
            children = item.values() if isinstance(item, dict) else item
            stack.extend((child, depth + 1) for child in children)
    return value


def _check_images(messages: list[Any], max_pixels: int) -> None:
    """Every image part's size from its header; ``_Refused`` 400 for a bad or oversized one."""
    for message in messages:
        content = message.get("content") if isinstance(message, dict) else None
        for part in content if isinstance(content, list) else ():
            if isinstance(part, dict) and part.get("type") == "image_url":
                url = part.get("image_url")
                url = url.get("url") if isinstance(url, dict) else url
                try:
                    data_url_image_size(url, max_pixels)
                except ValueError as exc:
                    raise _Refused(400, str(exc)) from None


def _error(status: int, message: str, kind: str) -> JSONResponse:
    body = {"error": {"message": message, "type": kind, "param": None, "code": status}}
    return JSONResponse(status_code=status, content=body)


def create_app(
    runner: Runner,
    model_name: str | None = None,
    *,
    max_body_bytes: int = MAX_BODY_BYTES,
    max_image_pixels: int = MAX_IMAGE_PIXELS,
) -> FastAPI:
    """The FastAPI app serving ``runner`` as model ``model_name`` (default: ``runner.name``);
    requests above ``max_body_bytes`` or with an image above ``max_image_pixels`` are refused."""
    name = model_name or runner.name
    created = int(time.time())
    app = FastAPI(title="StyleVLA model server", version="1")

    @app.get("/v1/models")
    def models() -> dict[str, Any]:
        return {
            "object": "list",
            "data": [{"id": name, "object": "model", "created": created, "owned_by": "stylevla"}],
        }

    @app.post("/v1/chat/completions")
    async def chat(request: Request) -> Any:
        try:
            body = _parse_json(await _read_body(request, max_body_bytes))
            if not isinstance(body, dict) or not isinstance(body.get("messages"), list):
                raise _Refused(400, "the request needs a list of messages")
            _check_images(body["messages"], max_image_pixels)
        except _Refused as exc:
            return _error(exc.status, exc.message, "invalid_request_error")
        if body.get("stream"):
            return _error(400, "streaming is not supported", "invalid_request_error")
        asked = body.get("model")
        if asked not in (None, "", name):
            return _error(404, f"the model {asked!r} does not exist; this is {name!r}", "not_found")
        try:
            text = await run_in_threadpool(runner.predict_messages, body["messages"])
        except ValueError as exc:
            return _error(400, str(exc), "invalid_request_error")
        except Exception as exc:
            return _error(500, f"{type(exc).__name__}: {exc}", "server_error")
        return {
            "id": f"chatcmpl-{uuid.uuid4().hex}",
            "object": "chat.completion",
            "created": int(time.time()),
            "model": name,
            "choices": [
                {
                    "index": 0,
                    "message": {"role": "assistant", "content": text},
                    "finish_reason": "stop",
                    "logprobs": None,
                }
            ],
            "usage": {"prompt_tokens": 0, "completion_tokens": 0, "total_tokens": 0},
        }

    return app
