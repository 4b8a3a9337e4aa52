"""The viewer's HTTP server on localhost: what it serves, and that nothing outside the opened
folders can be read through it (``../``, absolute paths, URL-encoded forms, links)."""

from __future__ import annotations

import http.client
import json
import os
import re

import pytest

from stylevla.view.catalog import open_folders
from stylevla.view.server import create_app

from ..serving import LocalServer
from .conftest import copy_folder


def _get(port: int, path: str, host: str | None = None) -> tuple[int, bytes]:
    """GET ``path`` sent exactly as written (no client-side normalisation of ``..``)."""
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=30)
    conn.putrequest("GET", path, skip_host=host is not None, skip_accept_encoding=True)
    if host is not None:
        conn.putheader("Host", host)
    conn.endheaders()
    res = conn.getresponse()
    body = res.read()
    conn.close()
    return res.status, body


@pytest.fixture(scope="module")
def served(view_folders, tmp_path_factory):
    """A server over a copy of the dataset (with a link pointing out of it), the export and
    the runs; a secret file beside the folders."""
    root = tmp_path_factory.mktemp("served")
    data = copy_folder(view_folders.data, root / "data")
    (root / "secret.txt").write_text("not for the page")
    os.symlink(root / "secret.txt", data / "renders" / "link.png")
    catalog = open_folders([data, view_folders.export, view_folders.ctra, view_folders.oracle])
    server = LocalServer(create_app(catalog))
    with server:
        yield server.port, catalog, root


def _snapshot(*roots):
    return sorted(
        (str(p), p.stat().st_size, p.stat().st_mtime_ns) for r in roots for p in r.rglob("*")
    )


def test_pages_api_and_files(served, view_folders):
    port, _, _ = served
    before = _snapshot(view_folders.export, view_folders.ctra, view_folders.oracle)
    status, body = _get(port, "/")
    assert status == 200 and b"/static/app.js" in body
    for name in ("app.js", "app.css"):
        assert _get(port, f"/static/{name}")[0] == 200
    status, body = _get(port, "/api/scenarios")
    listing = json.loads(body)["scenarios"]
    sid = listing[0]["id"]
    scenario = json.loads(_get(port, f"/api/scenario/{sid}")[1])
    sample_id = scenario["rollouts"][0]["steps"][0]["id"]
    sample = json.loads(_get(port, f"/api/sample/{sample_id}")[1])
    for frame in sample["frames"]:
        status, png = _get(port, frame["url"])
        assert status == 200 and png.startswith(b"\x89PNG")
    run = json.loads(_get(port, "/api/run/r0")[1])
    assert run["samples"] and run["tables"] and run["figures"]
    assert _get(port, run["figures"][0])[0] == 200
    assert _get(port, "/api/sample/nothing__1__default__0000")[0] == 404
    assert _get(port, "/api/run/zz")[0] == 404
    assert _snapshot(view_folders.export, view_folders.ctra, view_folders.oracle) == before


def test_the_page_loads_nothing_from_elsewhere(served):
    """Offline: every src/href of the page is its own, the script and styles name no other
    host (the SVG namespace is a name, not a request)."""
    port, _, _ = served
    html = _get(port, "/")[1].decode()
    refs = re.findall(r'(?:src|href)="([^"]*)"', html)
    assert refs and all(r.startswith("/static/") or r.startswith("data:") for r in refs)
    js = _get(port, "/static/app.js")[1].decode()
    assert set(re.findall(r"https?://[^\s\"'`]*", js)) == {"http://www.w3.org/2000/svg"}
    css = _get(port, "/static/app.css")[1].decode()
    assert "url(" not in css and "@import" not in css


@pytest.mark.parametrize(
    "path",
    [
        "/files/d0/../secret.txt",
        "/files/d0/renders/../../secret.txt",
        "/files/d0/%2e%2e/secret.txt",
        "/files/d0/%2e%2e%2fsecret.txt",
        "/files/d0/renders/%2E%2E/%2E%2E/secret.txt",
        "/files/d0/..%2f..%2f..%2f..%2f..%2f..%2fetc%2fpasswd",
        "/files/d0/%252e%252e/secret.txt",
        "/files/d0//etc/passwd",
        "/files/d0/%2fetc%2fpasswd",
        "/files/d0/%2Fetc/passwd",
        "/files/d0/renders/link.png",
        "/files/d0/renders/a%00.png",
        "/files/d0/..\\secret.txt",
        "/files/e0/../data/manifest.json",  # another opened folder, but not through this one
        "/files/zz/manifest.json",
        "/static/../secret.txt",
        "/static/%2e%2e%2fsecret.txt",
        "/static/index.html",
    ],
)
def test_nothing_outside_the_folders(served, path):
    port, _, root = served
    assert (root / "secret.txt").is_file()
    status, body = _get(port, path)
    assert status == 404, (path, status)
    assert b"not for the page" not in body and b"root:" not in body


def test_a_file_inside_is_served(served):
    """The control of the test above: the same request form reaches a file that is inside."""
    port, _, _ = served
    assert _get(port, "/files/d0/manifest.json")[0] == 200
    assert _get(port, "/files/d0/renders/%2e%2e/manifest.json")[0] == 200
    assert _get(port, "/files/e0/export_meta.json")[0] == 200


def test_only_local_host_names(served):
    port, _, _ = served
    assert _get(port, "/api/folders", host=f"127.0.0.1:{port}")[0] == 200
    assert _get(port, "/api/folders", host=f"localhost:{port}")[0] == 200
    assert _get(port, "/api/folders", host="attacker.example")[0] == 400
