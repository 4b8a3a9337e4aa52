"""Shared fixtures for the export tests: a small real dataset folder (Parquet shards written by
``DatasetStore`` and tiny PNG renders) with a mix of kept, not kept, unfiltered and unrendered
instances, so every filter of the export has something to drop."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
from PIL import Image

from stylevla.dataset.store import DatasetStore
from stylevla.styles import STYLES

from ..dataset.conftest import make_row

IMAGE_SIZE = (16, 12)


@dataclass
class ExportData:
    """A dataset folder and the rows written into it (keyed by instance id)."""

    data_dir: Path
    rows: dict[str, dict[str, Any]] = field(default_factory=dict)

    def ids(self, view: str = "bev", include_all: bool = False) -> set[str]:
        """Instance ids the export should keep for ``view`` (before rejects)."""
        return {
            iid
            for iid, r in self.rows.items()
            if (include_all or r["kept"])
            and r[f"{view}_path"]
            and (self.data_dir / r[f"{view}_path"]).is_file()
        }


def colour(index: int) -> tuple[int, int, int]:
    """The fill colour of the ``index``-th render (lets a test check the decoded image)."""
    return (index * 37 % 256, index * 11 % 256, 200)


def build_export_data(
    data_dir: Path,
    n_scenarios: int = 6,
    steps: int = 2,
    horizon_s: float = 5.0,
    maps: int | None = None,
    accel_offset: float = 0.0,
) -> ExportData:
    """``n_scenarios`` scenarios × 5 styles × ``steps`` steps, with non-round kinematics (so
    rounding matters), several agents, some instances not kept or unfiltered, some without a
    BEV or FPV render and one BEV path pointing at a missing file. Each scenario is a map of
    its own, or with ``maps`` the (CommonRoad) scenarios share that many maps
    (``ZAM_Export-{k % maps}``). ``accel_offset`` is subtracted from every future's constant
    acceleration (0.21 - 0.05 per style index): 2.1 makes Sporty and Safety brake harder than
    2 m/s², the other three not."""
    store = DatasetStore(data_dir)
    data = ExportData(data_dir)
    index = 0
    for k in range(n_scenarios):
        sid = f"ZAM_Export-{k}_1_T-1" if maps is None else f"ZAM_Export-{k % maps}_{k + 1}_T-1"
        shard = []
        for si, style in enumerate(STYLES):
            for step in range(steps):
                row = make_row(
                    style,
                    scenario_id=sid,
                    step=step,
                    v=6.0 + 0.3711 * index,
                    a=0.2137 - 0.05 * si - accel_offset,
                    horizon_s=horizon_s,
                    conformance=90.0,
                    kept=(k + si + step) % 4 != 0,
                )
                if maps is not None:
                    row["source"] = "commonroad"  # synthetic scenarios are maps of their own
                if index == 3:
                    row["kept"] = None  # never filtered
                row["agents"] = [
                    {
                        "id": 100 + j,
                        "type": "truck" if j % 2 else "car",
                        "x": 5.125 + 3.3 * j,
                        "y": -1.75 + 0.5 * j,
                        "v": 4.0 + j,
                        "heading": 0.0123 * j,
                        "length": 4.5,
                        "width": 1.8,
                    }
                    for j in range(1 + index % 3)
                ]
                iid = row["instance_id"]
                for view in ("bev", "fpv"):
                    rendered = (index + (view == "fpv")) % 5 != 2
                    if view == "fpv" and k == 0:
                        rendered = False
                    if rendered:
                        rel = f"renders/{view}/{iid}.png"
                        (data_dir / rel).parent.mkdir(parents=True, exist_ok=True)
                        Image.new("RGB", IMAGE_SIZE, colour(index)).save(data_dir / rel)
                        row[f"{view}_path"] = rel
                if index == 7:
                    row["bev_path"] = "renders/bev/missing.png"
                shard.append(row)
                data.rows[iid] = row
                index += 1
        store.write_shard(sid, shard)
    return data


@pytest.fixture(scope="session")
def export_data(tmp_path_factory) -> ExportData:
    """A 5 s dataset built once per session (tests only read it)."""
    return build_export_data(tmp_path_factory.mktemp("export_data"))
