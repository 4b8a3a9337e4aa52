"""The viewer's HTTP server: one page, a JSON API over the catalogue, files of the folders.

Design: FastAPI (already the ``serve`` extra's server) with no template engine: the page is one
static HTML file, one script and one style sheet shipped in the package (``view/static``,
package data), so it works offline and loads nothing from elsewhere; the script asks the JSON
API for what it shows. Routes, all ``GET``:

- ``/`` and ``/static/{app.js,app.css}``: the page (a fixed list of names, nothing looked up);
- ``/api/folders``, ``/api/scenarios``, ``/api/scenario/{id}``, ``/api/sample/{id}``,
  ``/api/run/{folder}``, ``/api/drive/{folder}``, ``/api/episode/{folder}/{id}``: the catalogue
  (``view.catalog``); ``/api/episode/{folder}/{id}/frame/{i}``: tick *i*'s animation frame as
  PNG (``view.drive``); an unknown id is a 404;
- ``/files/{folder}/{path}``: a file inside an opened folder (renders, export images, figures),
  through ``view.files.resolve_under`` — a path outside the folder is a 404 whatever its
  spelling.

It binds 127.0.0.1 unless told otherwise, and answers only requests whose ``Host`` is the
address it listens on or a loopback name (``TrustedHostMiddleware``), so a web page elsewhere
cannot read the folders through DNS rebinding. JSON numbers that are NaN or infinite are sent
as ``null``. Nothing writes into the folders.
"""

from __future__ import annotations

import json
import math
from importlib import resources
from typing import Any

from fastapi import FastAPI, HTTPException
from fastapi.responses import FileResponse, JSONResponse, Response
from starlette.concurrency import run_in_threadpool
from starlette.middleware.trustedhost import TrustedHostMiddleware

from stylevla import folders
from stylevla.view.catalog import Catalog
from stylevla.view.files import OutsideError, resolve_under

#: The page's own files and their media types.
STATIC: dict[str, str] = {
    "index.html": "text/html; charset=utf-8",
    "app.js": "text/javascript; charset=utf-8",
    "app.css": "text/css; charset=utf-8",
}
LOOPBACK_HOSTS = ("127.0.0.1", "localhost", "[::1]", "::1")


def _clean(x: Any) -> Any:
    """A JSON-safe copy: NaN and infinities as None, tuples and sets as lists."""
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {str(k): _clean(v) for k, v in x.items()}
    if isinstance(x, list | tuple | set):
        return [_clean(v) for v in x]
    return x


class _Json(JSONResponse):
    def render(self, content: Any) -> bytes:
        return json.dumps(_clean(content), ensure_ascii=False, allow_nan=False).encode("utf-8")


def _static(name: str) -> bytes:
    return (resources.files("stylevla.view") / "static" / name).read_bytes()


def create_app(catalog: Catalog, host: str = "127.0.0.1") -> FastAPI:
    """The viewer's app over ``catalog`` (module docstring); ``host`` is the bind address."""
    app = FastAPI(title="stylevla view", docs_url=None, redoc_url=None, openapi_url=None)
    hosts = ["*"] if host in ("0.0.0.0", "::") else sorted({host, *LOOPBACK_HOSTS})
    app.add_middleware(TrustedHostMiddleware, allowed_hosts=hosts)

    @app.get("/")
    def index() -> Response:
        return Response(_static("index.html"), media_type=STATIC["index.html"])

    @app.get("/static/{name}")
    def static(name: str) -> Response:
        if name not in STATIC or name == "index.html":
            raise HTTPException(404, "no such file")
        return Response(_static(name), media_type=STATIC[name])

    @app.get("/api/folders")
    def api_folders() -> Response:
        return _Json(catalog.describe())

    async def _call(fn, *args) -> Response:
        try:
            return _Json(await run_in_threadpool(fn, *args))
        except KeyError as exc:
            raise HTTPException(404, f"not found: {exc.args[0] if exc.args else ''}") from None

    @app.get("/api/scenarios")
    async def api_scenarios() -> Response:
        return await _call(catalog.scenarios)

    @app.get("/api/scenario/{scenario_id}")
    async def api_scenario(scenario_id: str) -> Response:
        return await _call(catalog.scenario, scenario_id)

    @app.get("/api/sample/{sample_id}")
    async def api_sample(sample_id: str) -> Response:
        return await _call(catalog.sample, sample_id)

    @app.get("/api/run/{folder_id}")
    async def api_run(folder_id: str) -> Response:
        return await _call(catalog.run, folder_id)

    @app.get("/api/drive/{folder_id}")
    async def api_drive(folder_id: str) -> Response:
        return await _call(catalog.drive, folder_id)

    @app.get("/api/episode/{folder_id}/{episode_id}")
    async def api_episode(folder_id: str, episode_id: str) -> Response:
        return await _call(catalog.episode, folder_id, episode_id)

    @app.get("/api/episode/{folder_id}/{episode_id}/frame/{index}")
    async def api_frame(folder_id: str, episode_id: str, index: int) -> Response:
        try:
            reader = catalog.get(folder_id, folders.DRIVE).reader
            png = await run_in_threadpool(reader.frame, episode_id, index)
        except KeyError:
            raise HTTPException(404, "no such frame") from None
        return Response(png, media_type="image/png")

    @app.get("/files/{folder_id}/{path:path}")
    def files(folder_id: str, path: str) -> Response:
        folder = catalog.folders.get(folder_id)
        if folder is None:
            raise HTTPException(404, "not a file of this folder")
        try:
            target = resolve_under(folder.path, path)
        except OutsideError:
            raise HTTPException(404, "not a file of this folder") from None
        return FileResponse(target)

    return app


def serve(catalog: Catalog, host: str = "127.0.0.1", port: int = 8050) -> None:
    """Serve the viewer on ``host:port`` until stopped (uvicorn)."""
    from stylevla.extras import require

    uvicorn = require("uvicorn")
    uvicorn.run(create_app(catalog, host), host=host, port=int(port), log_level="warning")
