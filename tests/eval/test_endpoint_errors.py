"""Endpoint failures (401/403, unreachable, 5xx) over real HTTP: never scored as answers, the run
stops early, the answered lines are kept and a rerun asks the rest."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import threading
from pathlib import Path

import pytest
from fastapi.responses import JSONResponse

from stylevla.eval.run import MAX_ENDPOINT_ERRORS_IN_A_ROW, read_prediction_lines, run_predictions
from stylevla.eval.runners import make_runner
from stylevla.eval.runners.openai_runner import EndpointError
from stylevla.eval.samples import load_samples
from stylevla.eval.serve import create_app
from stylevla.export.llava import export_dataset

from ..export.conftest import build_export_data
from ..serving import LocalServer, free_port

SPEC = "baseline:constant-velocity"


@pytest.fixture(scope="module")
def export_dir(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("endpoint_export")
    build_export_data(root / "data", n_scenarios=4, steps=1)
    export_dataset(
        root / "data", root / "export", horizon=3.0, include_all=True, ratios=(0.25, 0.25, 0.5)
    )
    assert len(load_samples(root / "export", "test")) > MAX_ENDPOINT_ERRORS_IN_A_ROW
    return root / "export"


class Gate:
    """A real served baseline behind a middleware that refuses chosen requests (counting all)."""

    def __init__(self, status: int = 401, refuse=lambda n: True) -> None:
        self.requests = 0
        self.status = status
        self.refuse = refuse
        self.app = create_app(make_runner(SPEC), SPEC)

        @self.app.middleware("http")
        async def gate(request, call_next):
            if request.url.path.endswith("/chat/completions"):
                self.requests += 1
                if self.refuse(self.requests):
                    body = {"error": {"message": "Incorrect API key provided", "code": self.status}}
                    return JSONResponse(status_code=self.status, content=body)
            return await call_next(request)


def _runner(url: str, **kw):
    return make_runner(f"openai:{SPEC}", base_url=url, backoff=0.01, timeout=5.0, **kw)


def _lines(run_dir: Path) -> list[dict]:
    return read_prediction_lines(run_dir / "predictions.jsonl")


@pytest.mark.parametrize("status", [401, 403])
def test_refused_key_stops_at_once_and_writes_no_answer(export_dir, tmp_path, status):
    gate = Gate(status)
    with LocalServer(gate.app) as url, pytest.raises(EndpointError, match=f"HTTP {status}") as info:
        run_predictions(export_dir, "test", _runner(url), tmp_path / "run", concurrency=2)
    assert info.value.fatal and gate.requests <= 2  # at most the two requests in flight
    assert "stopped at once" in str(info.value) and "--api-key-env" in str(info.value)
    assert _lines(tmp_path / "run") == []
    meta = json.loads((tmp_path / "run" / "meta.json").read_text())
    assert "HTTP" in meta["sessions"][-1]["endpoint_error"] and meta["finished"] is None


def test_revoked_key_keeps_the_answered_lines_and_the_rerun_asks_the_rest(export_dir, tmp_path):
    n = len(load_samples(export_dir, "test"))
    revoked = {"on": True}
    gate = Gate(401, refuse=lambda k: revoked["on"] and k > 2)
    run = tmp_path / "run"
    with LocalServer(gate.app) as url:
        with pytest.raises(EndpointError):
            run_predictions(export_dir, "test", _runner(url), run)
        assert gate.requests == 3 and len(_lines(run)) == 2
        assert all(rec["ok"] for rec in _lines(run))
        revoked["on"] = False
        summary = run_predictions(export_dir, "test", _runner(url), run)
    assert summary["skipped"] == 2 and summary["asked"] == n - 2 and summary["ok"] == n - 2
    assert gate.requests == 3 + n - 2
    assert sorted(r["id"] for r in _lines(run)) == sorted(
        s.id for s in load_samples(export_dir, "test")
    )


def test_a_lone_server_error_is_not_scored_and_is_asked_again(export_dir, tmp_path):
    n = len(load_samples(export_dir, "test"))
    gate = Gate(503, refuse=lambda k: k == 2)
    run = tmp_path / "run"
    with LocalServer(gate.app) as url:
        with pytest.raises(EndpointError, match="1 sample") as info:
            run_predictions(export_dir, "test", _runner(url, max_retries=0), run)
        assert not info.value.fatal and len(_lines(run)) == n - 1
        assert all(rec["ok"] and rec["failure"] is None for rec in _lines(run))
        summary = run_predictions(export_dir, "test", _runner(url, max_retries=0), run)
    assert summary["asked"] == 1 and gate.requests == n + 1


class Hangup:
    """A real TCP server that accepts each connection and closes it at once (counting them)."""

    def __init__(self) -> None:
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(16)
        self.accepted = 0
        self.thread = threading.Thread(target=self._serve, daemon=True)

    def _serve(self) -> None:
        while True:
            try:
                conn, _ = self.sock.accept()
            except OSError:
                return
            self.accepted += 1
            conn.close()

    def __enter__(self) -> str:
        self.thread.start()
        return f"http://127.0.0.1:{self.sock.getsockname()[1]}/v1"

    def __exit__(self, *exc) -> None:
        self.sock.close()


def test_connection_errors_are_retried_then_stop_the_run(export_dir, tmp_path):
    server = Hangup()
    with server as url, pytest.raises(EndpointError, match="in a row") as info:
        run_predictions(export_dir, "test", _runner(url, max_retries=2), tmp_path / "run")
    assert not info.value.fatal and "cannot connect" in str(info.value)
    # each sample: 1 try + 2 retries; the run stops after MAX_ENDPOINT_ERRORS_IN_A_ROW samples
    assert server.accepted == 3 * MAX_ENDPOINT_ERRORS_IN_A_ROW
    assert _lines(tmp_path / "run") == []


def test_eval_on_a_closed_port_and_a_refused_key_exits_non_zero(export_dir, tmp_path):
    """The user's view: no Score, no metrics.json, one clear line, exit code ≠ 0."""
    env = {**os.environ, "STYLEVLA_TEST_KEY": "sk-wrong-key-0123456789"}

    def cli(url: str, out: Path) -> subprocess.CompletedProcess:
        cmd = [sys.executable, "-m", "stylevla", "eval", str(export_dir), "--model",
               f"openai:{SPEC}", "--base-url", url, "--out", str(out), "--max-retries", "1",
               "--api-key-env", "STYLEVLA_TEST_KEY"]  # fmt: skip
        return subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=120)

    res = cli(f"http://127.0.0.1:{free_port()}/v1", tmp_path / "closed")
    assert res.returncode != 0 and "Score" not in res.stdout, res.stdout + res.stderr
    assert "cannot connect" in res.stderr and "Traceback" not in res.stderr
    assert not (tmp_path / "closed" / "metrics.json").exists()
    gate = Gate(401)
    with LocalServer(gate.app) as url:
        res = cli(url, tmp_path / "refused")
    assert res.returncode != 0 and "Score" not in res.stdout
    assert "HTTP 401" in res.stderr and "Traceback" not in res.stderr
    assert "sk-wrong-key" not in res.stderr + res.stdout and gate.requests == 1
    assert not (tmp_path / "refused" / "metrics.json").exists()


def test_report_refuses_a_run_stopped_by_its_endpoint(export_dir, tmp_path):
    from click.testing import CliRunner

    from stylevla.cli import main

    gate = Gate(401, refuse=lambda k: k > 1)
    with LocalServer(gate.app) as url, pytest.raises(EndpointError):
        run_predictions(export_dir, "test", _runner(url), tmp_path / "run")
    res = CliRunner().invoke(main, ["report", str(tmp_path / "run"), "--out", str(tmp_path / "r")])
    assert res.exit_code == 2 and "stopped on an endpoint error" in res.stderr
    assert not (tmp_path / "r").exists()
