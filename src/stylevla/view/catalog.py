"""The folders a ``stylevla view`` shows, joined into one catalogue of scenarios and samples.

Design: ``open_folders`` asks ``stylevla.folders`` what each given path is and opens a reader
for the four kinds the viewer shows (dataset, export, evaluation run, drive run); any other
path is a ``FolderError`` with one line. A run is scored against the export its ``meta.json``
names and an export was written from the dataset its ``export_meta.json`` names; those folders
are opened too (*linked*) when they exist and are of that kind, so a run alone shows its
frames, and they are the only other folders the server may read (``files``). A relative link is
tried against the working directory, then against the folder's ancestors (``export`` records
the path it was given). Folders get short ids (``d0``, ``e0``, ``r0``, ``c0``) that the page's
URLs use instead of paths.

Samples are joined by id — the planning instance id (``dataset.instance.make_instance_id``),
which the export keeps as its sample id and a run as its line id (``{id}@{style}`` for a
counterfactual query) — and scenarios by the id's scenario part. The scenario list carries,
per scenario, what its filters need (source, country, map, splits, and counts per style, run
failure class and end reason), so the page filters and counts without asking again. A sample
joins what every folder knows of it: the dataset row (every style's planner future, renders,
conformance), the export record (the prompt as sent, the export's image), each run's answers
with their numbers, each drive run's episodes of the scenario.
"""

from __future__ import annotations

import os
import re
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from stylevla import folders
from stylevla.dataset.instance import split_instance_id
from stylevla.styles import STYLES
from stylevla.view.dataset import DatasetReader
from stylevla.view.export import ExportReader
from stylevla.view.files import read_json, relative_to
from stylevla.view.overlay import STYLE_COLOURS, bev_polyline

#: The folder kinds the viewer shows, with their id prefix.
SHOWN: dict[str, str] = {
    folders.DATASET: "d",
    folders.EXPORT: "e",
    folders.EVAL_RUN: "r",
    folders.DRIVE: "c",
}
_MAP_RE = re.compile(r"^(?:C-)?([A-Z]{3}_[^_]*?-\d+)(?:_|$)")


def scenario_of(sample_id: str) -> str:
    """The scenario id of a sample (or closed-loop episode) id."""
    parsed = split_instance_id(sample_id)
    if parsed is not None:
        return parsed[0]
    return sample_id.split("__", 1)[0]


def map_of(scenario_id: str) -> str:
    """The map a scenario is on: its id up to the second number (``DEU_Flensburg-1``), the
    whole id when it has no such pattern."""
    m = _MAP_RE.match(scenario_id)
    return m.group(1) if m else scenario_id


def country_of(scenario_id: str) -> str:
    """The country code of a scenario id (its first three letters; ``ZAM``: made up)."""
    head = scenario_id.removeprefix("C-")[:3]
    return head if len(head) == 3 and head.isalpha() else "unknown"


@dataclass
class Folder:
    """One opened folder: id (in URLs), kind, resolved path, display name, reader."""

    id: str
    kind: str
    path: Path
    name: str
    reader: Any
    linked_from: str | None = None

    def describe(self) -> dict[str, Any]:
        return {
            "id": self.id,
            "kind": self.kind,
            "path": str(self.path),
            "name": self.name,
            "linked_from": self.linked_from,
        }


def _kind(path: Path) -> str:
    """The kind of ``path`` among ``SHOWN`` (``FolderError`` with one line otherwise). Only the
    shown kinds' markers are checked on the way in (their modules are the readers' own); the
    other kinds, whose modules can be heavy, only to name what a refused folder is."""
    if not path.exists():
        raise folders.FolderError(f"{path} does not exist")
    if not path.is_dir():
        raise folders.FolderError(f"{path} is a file, not a folder")
    for kind in SHOWN:
        if folders.is_kind(path, kind):
            return kind
    found = folders.kinds(path)
    kinds = list(SHOWN)
    shown = f"{', '.join(kinds[:-1])} or {kinds[-1]}"
    what = f"{'an' if found[0][0] in 'aeiou' else 'a'} {found[0]} folder" if found else (
        "an empty folder" if not any(path.iterdir()) else "a folder of no kind stylevla writes"
    )  # fmt: skip
    raise folders.FolderError(f"{path} is {what}; stylevla view shows {shown} folders")


def _find_link(value: str | None, base: Path, kind: str) -> Path | None:
    """The folder of ``kind`` a recorded path names: as given (absolute, or relative to the
    working directory), else relative to ``base`` and its ancestors; None if none is."""
    if not value:
        return None
    p = Path(value)
    candidates = [p] if p.is_absolute() else [p, *(a / p for a in [base, *base.parents])]
    for c in candidates:
        if folders.is_kind(c, kind):
            return c.resolve()
    return None


class Catalog:
    """The opened folders and the joins between them (module docstring)."""

    def __init__(self) -> None:
        self.folders: dict[str, Folder] = {}
        self.problems: list[str] = []

    # ------------------------------------------------------------------ opening
    def add(self, path: Path, kind: str, linked_from: str | None = None) -> Folder:
        """Open ``path`` as ``kind`` (once: a folder given twice or linked twice is one)."""
        path = path.resolve()
        for f in self.folders.values():
            if f.path == path:
                return f
        prefix = SHOWN[kind]
        n = sum(1 for f in self.folders.values() if f.kind == kind)
        fid = f"{prefix}{n}"
        if kind == folders.DATASET:
            reader: Any = DatasetReader(path)
        elif kind == folders.EXPORT:
            reader = ExportReader(path)
        elif kind == folders.DRIVE:
            from stylevla.view.drive import DriveReader

            reader = DriveReader(path)
        else:
            reader = None  # a run's reader needs its export (``_link``)
        names = {f.name for f in self.folders.values()}
        name = path.name if path.name not in names else f"{path.parent.name}/{path.name}"
        folder = Folder(fid, kind, path, name, reader, linked_from)
        self.folders[fid] = folder
        return folder

    def link(self) -> None:
        """Open the exports the runs name and the datasets the exports name (module
        docstring); give each run its reader."""
        for f in [f for f in self.folders.values() if f.kind == folders.EVAL_RUN]:
            from stylevla.view.runs import RunReader  # the evaluation (scipy): for runs only

            meta = read_json(f.path / "meta.json") or {}
            export = _find_link(meta.get("export_dir"), f.path, folders.EXPORT)
            if export is None:
                self.problems.append(
                    f"{f.name}: its export ({meta.get('export_dir') or 'not named'}) is not "
                    "there; answers are shown without frames or computed numbers"
                )
                f.reader = RunReader(f.path, None)
            else:
                f.reader = RunReader(f.path, self.add(export, folders.EXPORT, f.id).path)
        for f in [f for f in self.folders.values() if f.kind == folders.EXPORT]:
            data = _find_link(f.reader.data_dir(), f.path, folders.DATASET)
            if data is not None:
                self.add(data, folders.DATASET, f.id)

    def of_kind(self, kind: str) -> list[Folder]:
        return [f for f in self.folders.values() if f.kind == kind]

    def get(self, fid: str, kind: str | None = None) -> Folder:
        f = self.folders.get(fid)
        if f is None or (kind is not None and f.kind != kind):
            raise KeyError(fid)
        return f

    def file_url(self, folder: Folder, path: str | os.PathLike[str] | None) -> str | None:
        """The page URL of a file inside ``folder`` (None if missing or outside it)."""
        if not path:
            return None
        full = folder.path / path
        if not full.is_file():
            return None
        rel = relative_to(folder.path, full)
        return f"/files/{folder.id}/{rel}" if rel is not None else None

    # ------------------------------------------------------------------ scenario list
    def scenarios(self) -> dict[str, Any]:
        """Every scenario with its filter fields and counts (module docstring)."""
        rows: dict[str, dict[str, Any]] = {}

        def entry(sid: str) -> dict[str, Any]:
            if sid not in rows:
                rows[sid] = {
                    "id": sid,
                    "country": country_of(sid),
                    "map": map_of(sid),
                    "sources": set(),
                    "splits": set(),
                    "styles": Counter(),
                    "failures": Counter(),
                    "end_reasons": Counter(),
                    "instances": 0,
                    "samples": 0,
                    "episodes": 0,
                }
            return rows[sid]

        problems = list(self.problems)
        for f in self.of_kind(folders.DATASET):
            index = f.reader.index()
            problems += [f"{f.name}: {p}" for p in index.problems]
            table = index.table
            counts = table.group_by(["scenario_id", "style", "source"]).aggregate(
                [("instance_id", "count")]
            )
            for r in counts.to_pylist():
                e = entry(r["scenario_id"])
                e["styles"][r["style"]] += r["instance_id_count"]
                e["instances"] += r["instance_id_count"]
                if r["source"]:
                    e["sources"].add(r["source"])
            for sid, reasons in f.reader.end_reasons().items():
                if sid in rows:
                    rows[sid]["end_reasons"].update(reasons.values())
        have_instances = set(rows)
        for f in self.of_kind(folders.EXPORT):
            for split, records in f.reader.splits().items():
                for sid, rec in records.items():
                    meta = rec.get("meta") or {}
                    e = entry(str(meta.get("scenario_id") or scenario_of(sid)))
                    e["splits"].add(split)
                    e["samples"] += 1
                    if e["id"] not in have_instances:
                        e["styles"][str(meta.get("style"))] += 1
            problems += [f"{f.name}: {p}" for p in f.reader.problems()]
        for f in self.of_kind(folders.EVAL_RUN):
            data = f.reader.data()
            problems += [f"{f.name}: {p}" for p in data.problems]
            for sid, answers in data.answers.items():
                e = entry(scenario_of(sid))
                for a in answers:
                    if a["failure"]:
                        e["failures"][str(a["failure"])] += 1
        for f in self.of_kind(folders.DRIVE):
            for ep in f.reader.episodes().values():
                e = entry(str(ep.get("scenario_id") or scenario_of(str(ep.get("id")))))
                e["episodes"] += 1
                if ep.get("end_reason"):
                    e["end_reasons"][str(ep["end_reason"])] += 1
                if ep.get("source"):
                    e["sources"].add(str(ep["source"]))
                if e["id"] not in have_instances and ep.get("style"):
                    e["styles"][str(ep["style"])] += 1
                for t in ep.get("ticks") or []:
                    if isinstance(t, dict) and t.get("failure"):
                        e["failures"][str(t["failure"])] += 1
        out = []
        for e in sorted(rows.values(), key=lambda e: e["id"]):
            out.append(
                {
                    **e,
                    "sources": sorted(e["sources"]) or ["unknown"],
                    "splits": sorted(e["splits"]),
                    "styles": dict(e["styles"]),
                    "failures": dict(e["failures"]),
                    "end_reasons": dict(e["end_reasons"]),
                }
            )
        return {"scenarios": out, "problems": problems}

    # ------------------------------------------------------------------ one scenario
    def scenario(self, scenario_id: str) -> dict[str, Any]:
        """The rollouts of a scenario (planning problem × style) with their steps, from every
        dataset and export; ``KeyError`` if no folder has it."""
        steps: dict[tuple[int, str], dict[int, dict[str, Any]]] = {}
        end_reasons: dict[tuple[int, str], str] = {}
        for f in self.of_kind(folders.DATASET):
            for r in f.reader.scenario_rows(scenario_id).to_pylist():
                key = (int(r["planning_problem_id"]), str(r["style"]))
                steps.setdefault(key, {}).setdefault(int(r["step"]), {
                    "id": r["instance_id"], "step": int(r["step"]), "time_s": r["time_s"],
                    "kept": r["kept"], "conformance": r["conformance"], "split": None,
                })  # fmt: skip
            end_reasons.update(f.reader.end_reasons().get(scenario_id, {}))
        for f in self.of_kind(folders.EXPORT):
            for split, records in f.reader.splits().items():
                for sid in records:
                    parsed = split_instance_id(sid)
                    if parsed is None or parsed[0] != scenario_id or parsed[4]:
                        continue  # a recovery rollout's sample is not on the scenario's timeline
                    _, pp, style, step, _ = parsed
                    s = steps.setdefault((pp, style), {}).setdefault(
                        step,
                        {
                            "id": sid,
                            "step": step,
                            "time_s": None,
                            "kept": None,
                            "conformance": None,
                            "split": None,
                        },
                    )
                    s["split"] = split
        episodes = [
            {"drive": f.id, **f.reader.summary(ep)}
            for f in self.of_kind(folders.DRIVE)
            for ep in f.reader.episodes().values()
            if ep.get("scenario_id") == scenario_id
        ]
        if not steps and not episodes:
            raise KeyError(scenario_id)
        rollouts = []
        for (pp, style), by_step in sorted(
            steps.items(), key=lambda kv: (kv[0][0], _rank(kv[0][1]))
        ):
            rollouts.append(
                {
                    "planning_problem_id": pp,
                    "style": style,
                    "end_reason": end_reasons.get((pp, style)),
                    "steps": [by_step[k] for k in sorted(by_step)],
                }
            )
        return {"id": scenario_id, "rollouts": rollouts, "episodes": episodes}

    # ------------------------------------------------------------------ one sample
    def sample(self, sample_id: str) -> dict[str, Any]:
        """Everything the folders know of one sample (module docstring); ``KeyError`` if none
        has it."""
        parsed = split_instance_id(sample_id)
        out: dict[str, Any] = {
            "id": sample_id,
            "scenario_id": parsed[0] if parsed else scenario_of(sample_id),
            "planning_problem_id": parsed[1] if parsed else None,
            "style": parsed[2] if parsed else None,
            "step": parsed[3] if parsed else None,
            "recovery": parsed[4] if parsed else None,  # the recovery rollout, 0 for a clean one
            "frames": [],
            "futures": {},
            "prompt": None,
            "answer": None,
            "split": None,
            "runs": [],
        }
        found = False
        row = None
        for f in self.of_kind(folders.DATASET):
            row = f.reader.row(sample_id)
            if row is not None:
                found = True
                out.update(
                    time_s=row.get("time_s"),
                    kept=row.get("kept"),
                    conformance=row.get("conformance"),
                    style_gap=row.get("style_gap"),
                    source=row.get("source"),
                    dataset=f.id,
                )
                for view in ("bev", "fpv"):
                    url = self.file_url(f, row.get(f"{view}_path"))
                    if url:
                        out["frames"].append(
                            {
                                "view": view,
                                "url": url,
                                "folder": f.id,
                                "size": _image_size(f.path / row[f"{view}_path"]),
                            }
                        )
                own = row.get("style")
                futures = dict(row.get("style_futures") or {})
                futures[own] = row.get("future")
                out["futures"] = {s: [r[1:6] for r in futures[s]] for s in STYLES if futures.get(s)}
                break
        for f in self.of_kind(folders.EXPORT):
            hit = f.reader.record(sample_id)
            if hit is None:
                continue
            found = True
            split, rec = hit
            meta = rec.get("meta") or {}
            out["split"] = split
            out["prompt"] = {"text": f.reader.prompt(rec), "from": f"{f.name} (as exported)"}
            out["answer"] = f.reader.answer(rec)
            out["command"] = meta.get("command")
            view = str(meta.get("view") or f.reader.view)
            if not any(fr["view"] == view for fr in out["frames"]):
                url = self.file_url(f, rec.get("image"))
                if url:
                    out["frames"].append(
                        {
                            "view": view,
                            "url": url,
                            "folder": f.id,
                            "size": _image_size(f.path / rec["image"]),
                        }
                    )
            horizon_futures = meta.get("style_futures") or {}
            out["futures"] = {s: horizon_futures[s] for s in STYLES if horizon_futures.get(s)}
            break
        if out["prompt"] is None and row is not None:
            out["prompt"] = _written_prompt(row)
        runs = []
        for f in self.of_kind(folders.EVAL_RUN):
            data = f.reader.data()
            answers = data.answers.get(sample_id)
            if answers is None:
                continue
            found = True
            table_row = next((r for r in data.samples if r["id"] == sample_id), None)
            runs.append(
                {
                    "run": f.id,
                    "name": f.name,
                    "model": f.reader.model,
                    "answers": answers,
                    "disagreement": (table_row or {}).get("disagreement"),
                }
            )
        out["runs"] = runs
        if not found:
            raise KeyError(sample_id)
        bev = next((fr for fr in out["frames"] if fr["view"] == "bev"), None)
        if bev is not None and bev["size"]:
            size = bev["size"][0]
            out["overlay"] = {
                "size": bev["size"],
                "futures": {s: bev_polyline(v, size) for s, v in out["futures"].items()},
                "answers": {
                    r["run"]: [
                        {
                            "style": a["style"],
                            "counterfactual": a["counterfactual"],
                            "points": bev_polyline(a["states"], size),
                        }
                        for a in r["answers"]
                        if a["states"]
                    ]
                    for r in runs
                },
            }
        return out

    # ------------------------------------------------------------------ runs
    def run(self, fid: str) -> dict[str, Any]:
        """A run's header numbers, report tables, figures and per-sample table."""
        f = self.get(fid, folders.EVAL_RUN)
        reader = f.reader
        metrics = reader.metrics()
        data = reader.data()
        return {
            "id": f.id,
            "name": f.name,
            "model": reader.model,
            "split": reader.split,
            "counts": metrics.get("counts"),
            "overall": metrics.get("overall"),
            "evaluated": bool(metrics),
            "tables": reader.report_tables(),
            "figures": [u for u in (self.file_url(f, p) for p in reader.figures()) if u],
            "samples": data.samples,
            "problems": data.problems,
        }

    # ------------------------------------------------------------------ drive runs
    def drive(self, fid: str) -> dict[str, Any]:
        """A drive run's report tables and its episode list."""
        f = self.get(fid, folders.DRIVE)
        episodes = f.reader.episodes()
        problems = []
        if not f.reader.metrics():
            problems.append("no metrics.json yet: the run is still going or was stopped")
        return {
            "id": f.id,
            "name": f.name,
            "model": f.reader.model,
            "tables": f.reader.report_tables(),
            "episodes": [f.reader.summary(ep) for _, ep in sorted(episodes.items())],
            "problems": problems,
        }

    def episode(self, fid: str, episode_id: str) -> dict[str, Any]:
        """One episode line of a drive run, with its animation's frame count and URLs."""
        f = self.get(fid, folders.DRIVE)
        ep = f.reader.episodes().get(episode_id)
        if ep is None:
            raise KeyError(episode_id)
        anim = f.reader.animation_path(ep)
        return {
            **ep,
            "drive": f.id,
            "frames": f.reader.frame_count(ep),
            "frame_url": f"/api/episode/{f.id}/{episode_id}/frame",
            "animation_url": self.file_url(f, anim) if anim else None,
        }

    def describe(self) -> dict[str, Any]:
        return {
            "folders": [f.describe() for f in self.folders.values()],
            "styles": list(STYLES),
            "colours": STYLE_COLOURS,
            "problems": self.problems,
        }


def _rank(style: str) -> int:
    return STYLES.index(style) if style in STYLES else len(STYLES)


def _image_size(path: Path) -> list[int] | None:
    """(width, height) from the image header (nothing is decoded), None if unreadable."""
    from PIL import Image

    try:
        with Image.open(path) as im:
            return [int(im.size[0]), int(im.size[1])]
    except (OSError, ValueError):
        return None


def _written_prompt(row: dict[str, Any]) -> dict[str, str] | None:
    """The BEV prompt ``stylevla export`` would write for a dataset row (default template,
    seed 0), for a dataset that has no export."""
    from stylevla.export.prompts import bev_prompt, command_rng, style_command

    try:
        command = style_command(str(row["style"]), command_rng(0, str(row["instance_id"])))
        text = bev_prompt(row, command)
    except (KeyError, TypeError, ValueError) as exc:
        return {"text": f"(no prompt: {exc})", "from": "dataset row"}
    return {"text": text, "from": "written as stylevla export would (default template, seed 0)"}


def open_folders(paths: list[str | os.PathLike[str]]) -> Catalog:
    """A catalogue of ``paths`` and the folders they link to; ``FolderError`` (one line) for a
    path that is not a folder the viewer shows, before anything is served."""
    if not paths:
        raise folders.FolderError("give at least one folder")
    catalog = Catalog()
    for p in paths:
        path = Path(p)
        catalog.add(path, _kind(path))
    catalog.link()
    return catalog
