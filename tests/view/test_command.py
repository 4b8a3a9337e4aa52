"""``stylevla view`` as a user runs it: one line and exit 2 for a folder it does not show; the
server on 127.0.0.1 by default."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time
import urllib.request

import pytest
from click.testing import CliRunner

from stylevla.cli import main

from ..serving import free_port


@pytest.mark.parametrize("what", ["missing", "file", "empty", "report", "training"])
def test_not_a_folder_it_shows(tmp_path, what):
    path = tmp_path / "folder"
    if what == "file":
        path.write_text("x")
    elif what != "missing":
        path.mkdir()
    if what == "report":
        (path / "comparison.json").write_text("{}")
    if what == "training":
        (path / "train_config.yaml").write_text("epochs: 1\n")
    res = CliRunner().invoke(main, ["view", str(path)])
    assert res.exit_code == 2
    lines = res.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and str(path) in lines[0]


def test_serves_on_localhost_by_default(view_folders):
    port = free_port()
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen(
        [sys.executable, "-m", "stylevla", "view", str(view_folders.ctra), "--port", str(port)],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env=env,
    )
    try:
        out = []
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            line = proc.stdout.readline()
            out.append(line)
            if "stylevla view on" in line or not line:
                break
        assert f"http://127.0.0.1:{port}/" in "".join(out), "".join(out)
        assert any("export:" in x and "named by ctra" in x for x in out)
        for _ in range(100):
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/api/folders") as r:
                    info = json.load(r)
                break
            except OSError:
                time.sleep(0.1)
        assert {f["kind"] for f in info["folders"]} == {"evaluation run", "export", "dataset"}
        other = socket.gethostbyname(socket.gethostname())
        if not other.startswith("127."):  # an address of this machine that is not loopback
            with pytest.raises(OSError), socket.create_connection((other, port), timeout=2):
                pass
    finally:
        proc.terminate()
        proc.wait(timeout=20)
