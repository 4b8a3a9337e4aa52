"""``stylevla render`` and ``export`` end to end on a real scenario: frames, paths, resume, QC."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from PIL import Image

from stylevla.dataset.build import BuildConfig, build_dataset
from stylevla.dataset.store import DatasetStore
from stylevla.export.answer import answer_states, parse_answer_strict
from stylevla.export.llava import export_dataset
from stylevla.render.run import RenderConfig, render_dataset

from ..conftest import SHARED_SCENARIOS


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    out = tmp_path_factory.mktemp("render") / "data"
    tutorial = next(p for p in SHARED_SCENARIOS if p.stem.startswith("ZAM_Tutorial"))
    build_dataset([str(tutorial)], out, BuildConfig(samples=100), workers=0)
    summary = render_dataset(out, RenderConfig(), workers=0)
    return out, summary


def test_every_instance_gets_both_views(rendered):
    out, summary = rendered
    rows = DatasetStore(out).read_instances().to_pylist()
    assert summary.rendered["bev"] == summary.rendered["fpv"] == len(rows) > 0
    for r in rows:
        bev = Image.open(out / r["bev_path"])
        fpv = Image.open(out / r["fpv_path"])
        assert bev.size == (448, 448) and fpv.size == (800, 450)
    quality = json.loads((out / "renders" / "quality.json").read_text())
    assert quality["counts"]["rendered"] == {"bev": len(rows), "fpv": len(rows)}


def test_rerun_skips_rendered_frames(rendered):
    out, _ = rendered
    before = {p.name: p.stat().st_mtime_ns for p in (out / "instances").glob("*.parquet")}
    again = render_dataset(out, RenderConfig(), workers=0)
    assert sum(again.rendered.values()) == 0 and again.existing["bev"] > 0
    after = {p.name: p.stat().st_mtime_ns for p in (out / "instances").glob("*.parquet")}
    assert before == after


def test_export_of_real_renders_round_trips(rendered, tmp_path):
    out, _ = rendered
    summary = export_dataset(out, tmp_path / "export", view="bev", include_all=True)
    rows = {r["instance_id"]: r for r in DatasetStore(out).read_instances().to_pylist()}
    datasets = pytest.importorskip("datasets")
    n = 0
    for split in ("train", "val", "test"):
        path = tmp_path / "export" / f"llava_{split}.json"
        samples = json.loads(path.read_text())
        if samples:
            loaded = datasets.load_dataset("json", data_files=str(path), split="train")
            assert loaded.num_rows == len(samples)
        for s in samples:
            gpt = s["conversations"][1]["value"]
            assert np.array_equal(parse_answer_strict(gpt), answer_states(rows[s["id"]]))
            assert (tmp_path / "export" / s["image"]).exists()
            meta = s["meta"]
            row = rows[s["id"]]
            assert meta["current_state"] == [
                0.0,
                0.0,
                row["ego_history"][-1][3],
                row["ego_history"][-1][4],
                0.0,
            ]
            own = np.asarray(meta["style_futures"][meta["style"]])
            assert np.allclose(own, np.asarray(row["future"])[:, 1:6])
            n += 1
    assert n == summary["counts"]["exported"] == len(rows)
    filters = json.loads((tmp_path / "export" / "style_filters.json").read_text())
    assert set(filters["styles"]) <= {r["style"] for r in rows.values()}


def test_carla_backend_without_a_server_fails_fast(rendered):
    out, _ = rendered
    res = subprocess.run(
        [
            sys.executable,
            "-m",
            "stylevla",
            "render",
            str(out),
            "--views",
            "fpv",
            "--backend",
            "carla",
            "--carla-port",
            "1",
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert res.returncode == 2
    assert "CARLA" in res.stderr or "carla" in res.stderr.lower()


def test_kept_only_draws_the_kept_instances_and_a_rerun_the_rest(rendered, tmp_path):
    """``--kept-only`` draws exactly the conformance-kept instances, leaves the others' paths
    empty and counts them; a run without it then draws only those others."""
    import shutil

    src, _ = rendered
    out = tmp_path / "data"
    shutil.copytree(src, out, ignore=shutil.ignore_patterns("renders"))
    rows = DatasetStore(out).read_instances().to_pylist()
    kept = {r["instance_id"] for r in rows if r["kept"]}
    assert 0 < len(kept) < len(rows)  # the fixture has both, or this test says nothing

    summary = render_dataset(out, RenderConfig(views=("bev",), kept_only=True), workers=0)
    assert summary.rendered["bev"] + sum(summary.rejected.values()) == len(kept)
    assert summary.not_kept["bev"] == len(rows) - len(kept)
    after = DatasetStore(out).read_instances().to_pylist()
    for r in after:
        drawn = (out / "renders" / "bev" / f"{r['instance_id']}.png").exists()
        assert drawn == bool(r["bev_path"])
        if r["instance_id"] not in kept:
            assert not drawn and r["bev_path"] == ""
    quality = json.loads((out / "renders" / "quality.json").read_text())
    assert quality["counts"]["not_kept"] == {"bev": len(rows) - len(kept)}

    rest = render_dataset(out, RenderConfig(views=("bev",)), workers=0)
    assert rest.existing["bev"] == summary.rendered["bev"]
    assert rest.rendered["bev"] + sum(rest.rejected.values()) == len(rows) - summary.rendered["bev"]
    assert not rest.not_kept


def test_a_render_in_which_every_shard_fails_says_so_and_exits_non_zero(rendered, tmp_path):
    """Scenario files gone after the build: each shard records why, and the command does not
    exit 0 having drawn nothing."""
    import shutil

    src, _ = rendered
    out = tmp_path / "data"
    shutil.copytree(src, out, ignore=shutil.ignore_patterns("renders"))
    manifest_path = out / "manifest.json"
    manifest = json.loads(manifest_path.read_text())
    for entry in manifest["scenarios"].values():
        entry["file"] = str(tmp_path / "gone.xml")
    manifest_path.write_text(json.dumps(manifest))
    res = subprocess.run(
        [sys.executable, "-m", "stylevla", "render", str(out), "--views", "bev", "--workers", "0"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert res.returncode != 0, res.stdout
    assert "no frame drawn" in res.stderr and "failed" in res.stdout
    assert not list(out.glob("renders/bev/*.png"))
