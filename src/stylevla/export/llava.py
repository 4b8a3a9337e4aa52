"""Export planning instances as instruction datasets (paper Sec. II-B/II-C, shared/DESIGN.md).

```
EXPORT_DIR/ llava_{train,val,test}.json · images/<instance_id>.png · hf/{train,val,test}.parquet ·
            llamafactory/{dataset_info.json, train.json, val.json, test.json} · export_meta.json
```
Design:
- ``hf`` (on by default; ``export --no-hf`` turns it off): the HF Parquet files embed every
  frame's bytes — new disk use, where ``images/`` are hard links to the renders (1.1 GB for
  the DAgger-3 export of ``docs/closed_loop.md``, 2.5 GB for the corpus FPV train split) — and
  nothing of this project reads them (the compact model, the evaluation and the peer trainers
  read the LLaVA / LLaMA-Factory JSON and ``images/``); without them ``hf/`` is removed (a
  folder of an earlier export would not match these samples) and ``files.hf`` is null;
- one pass builds one sample per selected instance (kept unless ``include_all``, rendered for
  the view, not on the review reject list, future at least as long as the horizon); every
  format is written from those same samples, so LLaVA, HF and LLaMA-Factory files agree;
- the human turn is ``<image>\\n`` + the view's prompt (``prompts``), the gpt turn is
  ``answer.format_answer`` of the future truncated to the horizon;
- splits are by map by default, by scenario on request (``splits.split_scenarios``; a map's
  scenarios share their roads), the ratios shares of the dataset's instances (whole maps at a
  time; every instance counts, exported or not, so every export of a dataset splits it the same
  way), with each traffic source's spread over the splits in ``export_meta.json``; the style command of an instance comes from
  ``prompts.command_rng(seed, instance_id)``, so it does not depend on what else is exported;
- ambiguous samples (``dataset.ambiguity``: the style's future within ``ambiguity_tol`` m ADE of
  every other style's from the same state, so the command changes nothing) are dropped from the
  splits in ``drop_ambiguous`` (``stylevla export``'s default: train only; the evaluation keeps
  every state and makes its own "distinct" choice). Splits are assigned before this filter, so
  they are the same with and without it;
- counterfactual training samples (``counterfactual``, on in ``stylevla export`` by default;
  train split only): for every kept train
  sample, each other style whose future from that state differs by ``ambiguity_tol`` or more
  gives one more sample: the same image, history, agents and goal, that style's command
  (``prompts.counterfactual_command``, the evaluation's own choice, id ``{instance_id}@{style}``)
  and that style's future as the answer; ``meta.counterfactual`` is true, ``meta.state_style``
  names the style whose rollout produced the state. val and test stay factual: the evaluation
  asks its own counterfactual queries there;
- recovery samples (``recovery``, on by default; instances of ``build --recovery K`` rollouts,
  ``planner.recovery``): kept, rendered recovery instances of scenarios in the train split are
  train samples (``meta.recovery`` true, ``meta.recovery_seed`` their rollout's seed) and go
  through the ambiguity filter and the counterfactual samples like the others; those of val and
  test scenarios (and of scenarios with no clean sample exported, whose split this export does
  not fix) are left out, so no state of a held-out map is trained on. The splits, the split and
  source reports and the style filters are computed from the clean instances alone, so an
  export with and without recovery samples has the same val and test files. Recovery samples
  need ``kept`` like the others unless ``recovery_unfiltered`` (the filter keeps few of them:
  their labels make up speed errors, which its longitudinal features read as atypical);
- the route section (a ``template`` with one, ``prompts.ROUTE_TEMPLATE``; ``export --route``):
  every selected instance gets its route from the source file the build planned
  (``dataset.route_rows``: reloaded and SHA-checked; instances whose file is gone or changed are
  left out and counted, the others go on); splits are assigned before, so they do not change;
- deterministic: samples are sorted by instance id and nothing time- or machine-dependent is
  written, so the same inputs and seed give byte-identical JSON and Parquet files;
- every file is written atomically; images are hard-linked from ``DATA_DIR/renders`` where the
  file system allows (copied otherwise) and left alone when already identical; images of
  instances no longer exported are removed. Use one EXPORT_DIR per view.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import os
import shutil
from collections import Counter
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq

from stylevla.dataset.ambiguity import AMBIGUITY_ADE_M, future_ade, is_ambiguous
from stylevla.dataset.instance import FUTURE_DT
from stylevla.dataset.stats import table_ii
from stylevla.dataset.store import DatasetStore, atomic_path, atomic_write_json
from stylevla.export.answer import format_answer, truncate_future
from stylevla.export.prompts import (
    DEFAULT_TEMPLATE,
    PromptTemplate,
    bev_prompt,
    command_rng,
    counterfactual_command,
    counterfactual_id,
    fpv_prompt,
    has_route_section,
    human_turn,
    style_command,
    with_command,
)
from stylevla.export.splits import (
    SPLIT_BY,
    SPLITS,
    check_ratios,
    fill_empty_splits,
    group_of,
    source_report,
    split_report,
    split_scenarios,
)
from stylevla.styles import STYLES

VIEWS: tuple[str, ...] = ("bev", "fpv")
IMAGES_DIR = "images"
HF_DIR = "hf"
LLAMAFACTORY_DIR = "llamafactory"
META_NAME = "export_meta.json"
#: Per-style MCD Gaussians fitted on the training split's answers (style adherence).
STYLE_FILTERS_NAME = "style_filters.json"
LLAVA_NAME = "llava_{split}.json"
#: Rows per Parquet row group / encoding chunk of the HF export (bounded memory with images).
HF_CHUNK_ROWS = 100

_COLUMNS = [
    "instance_id",
    "scenario_id",
    "source",
    "style",
    "horizon_s",
    "ego_history",
    "agents",
    "goal",
    "future",
    "features",
    "style_futures",
    "kept",
    "bev_path",
    "fpv_path",
    "recovery",
    "recovery_seed",
    # what the route section is computed from (``dataset.route_rows.ROUTE_COLUMNS``)
    "planning_problem_id",
    "source_sha256",
    "frame",
]
_TOL = 1e-6


def read_export_meta(export_dir: str | os.PathLike[str]) -> dict[str, Any]:
    """``export_meta.json`` of an export (its settings, split report and prompt template), or
    ``{}`` for a directory written without one."""
    path = Path(export_dir) / META_NAME
    return json.loads(path.read_text(encoding="utf-8")) if path.is_file() else {}


def export_view(export_dir: str | os.PathLike[str]) -> str | None:
    """The view (``bev`` / ``fpv``) ``export_meta.json`` says the export was written for; None
    for a directory written without one."""
    return read_export_meta(export_dir).get("settings", {}).get("view")


def export_template(export_dir: str | os.PathLike[str]) -> PromptTemplate:
    """The prompt template ``export_meta.json`` says the export was written with (the default
    for an export written without one); unknown fields of a newer writer are ignored."""
    data = read_export_meta(export_dir).get("template")
    if not data:
        return DEFAULT_TEMPLATE
    names = {f.name for f in dataclasses.fields(PromptTemplate)}
    return PromptTemplate(**{k: v for k, v in data.items() if k in names})


def llava_path(out_dir: str | os.PathLike[str], split: str) -> Path:
    """``EXPORT_DIR/llava_{split}.json``."""
    return Path(out_dir) / LLAVA_NAME.format(split=split)


def read_llava_split(
    export_dir: str | os.PathLike[str], split: str, limit: int | None = None
) -> list[dict[str, Any]]:
    """The records of ``EXPORT_DIR/llava_{split}.json`` in file order (the first ``limit``):
    the one reader of the file (evaluation, training, prompt optimisation). A missing file is a
    ``FileNotFoundError`` that says to export first, anything but a JSON list a ``ValueError``."""
    path = llava_path(export_dir, split)
    if not path.is_file():
        raise FileNotFoundError(f"{path} not found; export the dataset first (stylevla export)")
    records = json.loads(path.read_text(encoding="utf-8"))
    if not isinstance(records, list):
        raise ValueError(f"{path}: expected a JSON list of records")
    if limit is not None:
        if limit < 0:
            raise ValueError(f"limit must be non-negative, got {limit}")
        records = records[: int(limit)]
    return records


def hf_path(out_dir: str | os.PathLike[str], split: str) -> Path:
    """``EXPORT_DIR/hf/{split}.parquet`` (load with ``datasets.load_dataset("parquet", ...)``)."""
    return Path(out_dir) / HF_DIR / f"{split}.parquet"


def llamafactory_name(view: str, split: str) -> str:
    """Dataset name in ``llamafactory/dataset_info.json``, e.g. ``stylevla_bev_train``."""
    return f"stylevla_{view}_{split}"


# --------------------------------------------------------------------------- selection
def _check_horizon(horizon: float) -> float:
    h = float(horizon)
    n = round(h / FUTURE_DT) if math.isfinite(h) else 0
    if n < 1 or abs(n * FUTURE_DT - h) > _TOL:
        raise ValueError(f"horizon must be a positive multiple of {FUTURE_DT} s, got {horizon}")
    return n * FUTURE_DT


def _image_source(data_dir: Path, row: Mapping[str, Any], view: str) -> Path | None:
    rel = row.get(f"{view}_path") or ""
    if not rel:
        return None
    path = data_dir / rel
    return path if path.is_file() else None


def _select(
    rows: list[dict[str, Any]],
    data_dir: Path,
    view: str,
    include_all: bool,
    rejects: set[str],
) -> tuple[list[tuple[dict[str, Any], Path]], dict[str, int]]:
    """The exportable rows with their image, sorted by instance id, and how many were dropped
    for which reason (in the order the filters run)."""
    counts = {"instances": len(rows), "not_kept": 0, "rejected": 0, "no_image": 0}
    selected = []
    for row in rows:
        if not include_all and not row.get("kept"):
            counts["not_kept"] += 1
        elif row["instance_id"] in rejects or row["scenario_id"] in rejects:
            counts["rejected"] += 1
        elif (src := _image_source(data_dir, row, view)) is None:
            counts["no_image"] += 1
        else:
            selected.append((row, src))
    selected.sort(key=lambda item: item[0]["instance_id"])
    seen = Counter(row["instance_id"] for row, _ in selected)
    dupes = sorted(i for i, n in seen.items() if n > 1)
    if dupes:
        raise ValueError(f"duplicate instance ids in {data_dir}: {dupes[:5]}")
    return selected, counts


def _check_rows_horizon(selected: list[tuple[dict[str, Any], Path]], horizon: float) -> None:
    short = [row for row, _ in selected if (row.get("horizon_s") or 0.0) < horizon - _TOL]
    if short:
        have = sorted({float(row.get("horizon_s") or 0.0) for row in short})
        raise ValueError(
            f"requested horizon {horizon:.1f} s, but {len(short)} of {len(selected)} instances "
            f"were planned for only {', '.join(f'{h:.1f}' for h in have)} s (e.g. "
            f"{short[0]['instance_id']}); export a horizon of at most {min(have):.1f} s or "
            f"rebuild the dataset with a longer horizon"
        )


# --------------------------------------------------------------------------- samples
def _sample(
    row: dict[str, Any],
    view: str,
    horizon: float,
    seed: int,
    split: str,
    template: PromptTemplate,
    held_out_eval: bool,
) -> dict[str, Any]:
    """Everything every format needs for one instance."""
    iid = row["instance_id"]
    held_out = held_out_eval and split != "train"
    command = style_command(row["style"], command_rng(seed, iid), held_out=held_out)
    make_prompt = bev_prompt if view == "bev" else fpv_prompt
    prompt = make_prompt(row, command, template, horizon=horizon)
    try:
        answer = format_answer(truncate_future(row["future"], horizon))
    except ValueError as exc:
        raise ValueError(f"instance {iid}: {exc}") from None
    return {
        "id": iid,
        "split": split,
        "image": f"{IMAGES_DIR}/{iid}.png",
        "prompt": prompt,
        "human": human_turn(prompt),
        "answer": answer,
        "style": row["style"],
        "scenario_id": row["scenario_id"],
        "command": command,
        "eval": _eval_context(row, horizon),
        "gaps": _gaps(row, horizon),
        "recovery": bool(row.get("recovery")),
        "recovery_seed": row.get("recovery_seed"),
    }


def _gaps(row: Mapping[str, Any], horizon: float) -> dict[str, float]:
    """ADE from this style's future to every other style's, both cut to ``horizon``."""
    own = truncate_future(row["future"], horizon)
    return {
        k: future_ade(own, truncate_future(v, horizon))
        for k, v in (row.get("style_futures") or {}).items()
        if v is not None and k != row["style"]
    }


def _counterfactuals(
    s: Mapping[str, Any], row: Mapping[str, Any], horizon: float, seed: int, tol: float
) -> list[dict[str, Any]]:
    """Sample ``s``'s state asked with each other style's command whose future differs by
    ``tol`` or more (``STYLES`` order), that style's future as the answer."""
    out = []
    for style in STYLES:
        gap = s["gaps"].get(style)
        if gap is None or not math.isfinite(gap) or gap < tol:
            continue
        command = counterfactual_command(style, s["id"], seed)
        prompt = with_command(s["prompt"], s["command"], command)
        answer = format_answer(truncate_future(row["style_futures"][style], horizon))
        out.append(
            {
                **s,
                "id": counterfactual_id(s["id"], style),
                "prompt": prompt,
                "human": human_turn(prompt),
                "answer": answer,
                "style": style,
                "command": command,
                "counterfactual": {"state_style": s["style"], "factual_id": s["id"]},
            }
        )
    return out


def _states(rows: Sequence[Sequence[float]] | None, horizon: float) -> list[list[float]] | None:
    """``[t, x, y, v, a, heading]`` rows cut to ``horizon`` as ``[x, y, v, a, heading]``."""
    if rows is None:
        return None
    return [list(map(float, r[1:6])) for r in truncate_future(rows, horizon)]


def _eval_context(row: Mapping[str, Any], horizon: float) -> dict[str, Any]:
    """What the evaluation needs beyond the answer, so it reads EXPORT_DIR alone.

    ``current_state``: the ego state at t = 0 in the ego frame (KCE starts from it);
    ``style_futures``: every style's choice from this same state (this style's is the ground
    truth), for style contrast on identical scenes; ``agents``: for distance-to-obstacle features.
    """
    last = row["ego_history"][-1]
    futures = {k: _states(v, horizon) for k, v in (row.get("style_futures") or {}).items()}
    futures[row["style"]] = _states(row["future"], horizon)
    return {
        "current_state": [0.0, 0.0, float(last[3]), float(last[4]), 0.0],
        "style_futures": futures,
        "agents": list(row.get("agents") or []),
    }


def _llava_record(s: Mapping[str, Any], view: str, horizon: float) -> dict[str, Any]:
    return {
        "id": s["id"],
        "image": s["image"],
        "conversations": [
            {"from": "human", "value": s["human"]},
            {"from": "gpt", "value": s["answer"]},
        ],
        "meta": {
            "style": s["style"],
            "scenario_id": s["scenario_id"],
            "instance_id": (s.get("counterfactual") or {}).get("factual_id", s["id"]),
            "view": view,
            "horizon": horizon,
            "command": s["command"],
            "counterfactual": bool(s.get("counterfactual")),
            "recovery": bool(s.get("recovery")),
            "recovery_seed": s.get("recovery_seed"),
            # every record has the same keys (datasets infers one schema for all splits)
            **(s.get("counterfactual") or {"state_style": s["style"], "factual_id": None}),
            **s["eval"],
        },
    }


def _messages(s: Mapping[str, Any]) -> list[dict[str, str]]:
    return [
        {"role": "user", "content": s["human"]},
        {"role": "assistant", "content": s["answer"]},
    ]


# --------------------------------------------------------------------------- writers
def _place_image(src: Path, dst: Path) -> None:
    """Make ``dst`` hold ``src``'s bytes: nothing if it already does, else hard link (copy where
    links are impossible) to a temporary name and rename, so ``dst`` is never half written."""
    if dst.exists():
        with contextlib.suppress(OSError):
            if os.path.samefile(src, dst):
                return
            if dst.stat().st_size == src.stat().st_size and dst.read_bytes() == src.read_bytes():
                return
    with atomic_path(dst, fsync=False) as tmp:  # the render's bytes: the renderer wrote them
        tmp.unlink()  # a hard link needs a free name
        try:
            os.link(src, tmp)
        except OSError:
            shutil.copyfile(src, tmp)


def _write_images(
    out_dir: Path, samples: Sequence[Mapping[str, Any]], sources: Sequence[Path]
) -> int:
    """Place every sample's image; remove ``images/*.png`` of instances not exported now (so the
    folder matches the JSON files). Returns how many were removed."""
    images = out_dir / IMAGES_DIR
    images.mkdir(parents=True, exist_ok=True)
    wanted = set()
    for s, src in zip(samples, sources, strict=True):
        dst = out_dir / s["image"]
        wanted.add(dst.name)
        _place_image(src, dst)
    removed = 0
    for path in images.iterdir():
        if path.suffix == ".png" and path.name not in wanted and path.is_file():
            path.unlink()
            removed += 1
    return removed


def _hf_features() -> Any:
    from datasets import Features, Image, List, Value

    text = Value("string")
    return Features(
        {
            "id": text,
            "image": Image(),
            "prompt": text,
            "answer": text,
            "style": text,
            "scenario_id": text,
            "command": text,
            "messages": List({"role": text, "content": text}),
        }
    )


def _chunks(items: Sequence[Any], size: int) -> Iterator[Sequence[Any]]:
    for start in range(0, len(items), size):
        yield items[start : start + size]


def _write_hf_split(path: Path, out_dir: Path, samples: Sequence[Mapping[str, Any]]) -> None:
    """One split as a ``datasets`` Parquet file with the image bytes embedded.

    Each chunk goes through ``datasets.Dataset.from_dict`` with the ``Image()`` feature (the
    same encoding ``Dataset.to_parquet`` writes, features in the schema metadata), and chunks are
    streamed into one file so memory stays bounded by ``HF_CHUNK_ROWS`` images.
    """
    from datasets import Dataset

    features = _hf_features()
    schema = features.arrow_schema
    with atomic_path(path) as tmp, pq.ParquetWriter(tmp, schema) as writer:
        for chunk in _chunks(samples, HF_CHUNK_ROWS):
            data = {
                "id": [s["id"] for s in chunk],
                "image": [
                    {"bytes": (out_dir / s["image"]).read_bytes(), "path": f"{s['id']}.png"}
                    for s in chunk
                ],
                "prompt": [s["prompt"] for s in chunk],
                "answer": [s["answer"] for s in chunk],
                "style": [s["style"] for s in chunk],
                "scenario_id": [s["scenario_id"] for s in chunk],
                "command": [s["command"] for s in chunk],
                "messages": [_messages(s) for s in chunk],
            }
            table = Dataset.from_dict(data, features=features).data.table
            writer.write_table(table.cast(schema), row_group_size=HF_CHUNK_ROWS)
        if not samples:
            writer.write_table(schema.empty_table())


def _write_llamafactory(
    out_dir: Path, view: str, by_split: Mapping[str, Sequence[Mapping[str, Any]]]
) -> Path:
    """``llamafactory/{split}.json`` (messages + images, also ms-swift's standard format) and
    ``dataset_info.json`` (sharegpt formatting with role/content tags, LLaMA-Factory data/README).

    Image paths are relative to ``llamafactory/``, which is LLaMA-Factory's default ``media_dir``
    when ``dataset_dir`` points there; ms-swift resolves relative paths against its working
    directory, so run it from ``llamafactory/``.
    """
    folder = out_dir / LLAMAFACTORY_DIR
    info = {}
    for split in SPLITS:
        records = [
            {"messages": _messages(s), "images": [f"../{s['image']}"]} for s in by_split[split]
        ]
        atomic_write_json(folder / f"{split}.json", records)
        info[llamafactory_name(view, split)] = {
            "file_name": f"{split}.json",
            "formatting": "sharegpt",
            "columns": {"messages": "messages", "images": "images"},
            "tags": {
                "role_tag": "role",
                "content_tag": "content",
                "user_tag": "user",
                "assistant_tag": "assistant",
            },
        }
    return atomic_write_json(folder / "dataset_info.json", info)


# --------------------------------------------------------------------------- entry point
def export_dataset(
    data_dir: Path,
    out_dir: Path,
    view: str = "bev",
    horizon: float = 3.0,
    ratios: Sequence[float] = (0.8, 0.1, 0.1),
    seed: int = 0,
    include_all: bool = False,
    rejects: set[str] | None = None,
    *,
    template: PromptTemplate = DEFAULT_TEMPLATE,
    held_out_eval: bool = False,
    split_by: str = "map",
    drop_ambiguous: Sequence[str] = (),
    counterfactual: bool = False,
    recovery: bool = True,
    recovery_unfiltered: bool = False,
    ambiguity_tol: float = AMBIGUITY_ADE_M,
    route_workers: int = 1,
    on_route_progress: Callable[[int, int], None] | None = None,
    hf: bool = True,
) -> dict[str, Any]:
    """Export ``DATA_DIR``'s instances to ``out_dir`` (layout in the module docstring).

    Returns the summary (settings, counts, split report with per-style balance, file names);
    ``export_meta.json`` holds the same plus each split's scenario ids and the prompt template.

    Keeps instances that passed the conformance filter (all if ``include_all``), that have an
    existing ``{view}_path`` render and whose instance id or scenario id is not in ``rejects``
    (the review reject list, ``stylevla.render.review.load_rejects``). The future is truncated to
    ``horizon``; instances planned for a shorter horizon are an error. ``template`` words the
    prompts; ``held_out_eval`` gives the val and test samples paraphrases from
    ``HELD_OUT_COMMANDS`` (train never gets them). ``split_by`` (``map`` or ``scenario``) keeps
    every scenario of a map, or each scenario, in one split; ``ratios`` are shares of those.
    ``drop_ambiguous`` names the splits whose ambiguous samples are dropped and ``counterfactual``
    adds counterfactual train samples, both with ``ambiguity_tol`` (module docstring); both are off
    here (this function's callers opt in) and on in the CLI's defaults. ``recovery`` exports the
    dataset's recovery instances as train samples (module docstring; False leaves them out);
    ``recovery_unfiltered`` takes them whether the conformance filter kept them or not (the
    clean samples still need ``kept``). A ``template`` with a route section
    (``prompts.ROUTE_TEMPLATE``, ``export --route``) gets each instance's route from the files the
    dataset was built from (``dataset.route_rows``, in ``route_workers`` processes,
    ``on_route_progress(i, n)`` per scenario); instances whose scenario no longer loads are left
    out, counted (``counts.no_route``) and their reasons kept (``route_failures``). ``hf``: write
    the HF Parquet files (module docstring; False removes ``hf/``). Raises
    ``ValueError`` with a readable message for bad options or when nothing is left to export.
    """
    if split_by not in SPLIT_BY:
        raise ValueError(f"split_by must be one of {', '.join(SPLIT_BY)}, got {split_by!r}")
    unknown = sorted(set(drop_ambiguous) - set(SPLITS))
    if unknown:
        raise ValueError(f"drop_ambiguous: unknown split(s) {unknown}; choose from {SPLITS}")
    if not (math.isfinite(ambiguity_tol) and ambiguity_tol > 0):
        raise ValueError(f"ambiguity_tol must be a positive number of metres, got {ambiguity_tol}")
    if view not in VIEWS:
        raise ValueError(f"view must be one of {', '.join(VIEWS)}, got {view!r}")
    horizon = _check_horizon(horizon)
    ratios = check_ratios(ratios)
    data_dir, out_dir = Path(data_dir), Path(out_dir)
    store = DatasetStore(data_dir)
    if not any(True for _ in store.iter_shards()):
        raise ValueError(f"no instances in {store.instances_dir}; build the dataset first")
    every_row = store.read_instances(columns=_COLUMNS).to_pylist()
    rows = [r for r in every_row if not r["recovery"]]
    recovery_rows = [r for r in every_row if r["recovery"]]
    rejects = {str(r) for r in (rejects or set())}
    selected, counts = _select(rows, data_dir, view, include_all, rejects)
    rec_selected, rec_counts = _select(
        recovery_rows if recovery else [],
        data_dir,
        view,
        include_all or recovery_unfiltered,
        rejects,
    )
    if not selected:
        raise ValueError(
            f"nothing to export from {data_dir} for view {view!r}: {counts['instances']} "
            f"instances, {counts['not_kept']} not kept, {counts['rejected']} rejected, "
            f"{counts['no_image']} without a {view} render"
            + ("" if include_all else " (include every instance with include_all)")
        )
    _check_rows_horizon(selected, horizon)
    route_failures: dict[str, str] = {}
    no_route = 0
    if has_route_section(template):
        selected, rec_selected, no_route, route_failures = _with_routes(
            data_dir, selected, rec_selected, route_workers, on_route_progress
        )
        if not selected:
            raise ValueError(
                f"nothing to export from {data_dir} with the route section: no instance's "
                f"scenario could be loaded again ({'; '.join(sorted(set(route_failures.values()))[:3])})"
            )

    sel_rows = [row for row, _ in selected]
    # the split weighs every instance of the dataset (not only the exported ones), so exports
    # with other selections put each map in the same split (splits module docstring)
    synthetic = {r["scenario_id"] for r in rows if r.get("source") == "synthetic"}
    per_scenario = Counter(r["scenario_id"] for r in rows)
    every = split_scenarios(list(per_scenario), split_by, ratios, seed, synthetic, per_scenario)
    assignment = fill_empty_splits(
        {r["scenario_id"]: every[r["scenario_id"]] for r in sel_rows},
        group_of(per_scenario, split_by, synthetic),
        ratios,
        per_scenario,
    )
    synthetic &= set(assignment)
    samples = [
        _sample(row, view, horizon, seed, assignment[row["scenario_id"]], template, held_out_eval)
        for row in sel_rows
    ]
    samples, kept_pairs, ambiguous = _without_ambiguous(
        samples, selected, drop_ambiguous, ambiguity_tol
    )
    sources = [src for _, src in kept_pairs]
    kept_rows = [row for row, _ in kept_pairs]
    if not samples:
        raise ValueError(
            f"nothing to export from {data_dir}: all {len(ambiguous)} selected samples are "
            f"ambiguous (every style's future within {ambiguity_tol:g} m ADE); export with "
            f"drop_ambiguous=() (--ambiguous keep) to keep them"
        )
    extra: list[dict[str, Any]] = []
    rec_train = [
        (row, src) for row, src in rec_selected if assignment.get(row["scenario_id"]) == "train"
    ]
    rec_samples = [
        _sample(row, view, horizon, seed, "train", template, held_out_eval) for row, _ in rec_train
    ]
    rec_samples, rec_pairs, rec_ambiguous = _without_ambiguous(
        rec_samples, rec_train, drop_ambiguous, ambiguity_tol
    )
    rec_rows = [row for row, _ in rec_pairs]
    sources += [src for _, src in rec_pairs]
    if counterfactual:
        for s, row in zip([*samples, *rec_samples], [*kept_rows, *rec_rows], strict=True):
            if s["split"] == "train":
                extra.extend(_counterfactuals(s, row, horizon, seed, ambiguity_tol))
    by_split = {split: [s for s in samples if s["split"] == split] for split in SPLITS}
    if extra or rec_samples:
        by_split["train"] = sorted(by_split["train"] + rec_samples + extra, key=lambda s: s["id"])
    factual_train = [s for s in by_split["train"] if not s.get("counterfactual")]
    n_clean = len(samples)
    samples = [*samples, *rec_samples]

    _write_images(out_dir, samples, sources)
    for split in SPLITS:
        atomic_write_json(
            llava_path(out_dir, split), [_llava_record(s, view, horizon) for s in by_split[split]]
        )
        if hf:
            _write_hf_split(hf_path(out_dir, split), out_dir, by_split[split])
    if not hf:
        shutil.rmtree(out_dir / HF_DIR, ignore_errors=True)
    _write_llamafactory(out_dir, view, by_split)
    _write_style_filters(out_dir, [s for s in factual_train if not s["recovery"]], seed)

    counts["ambiguous"] = {
        split: sum(
            1
            for r in sel_rows
            if r["instance_id"] in ambiguous and assignment[r["scenario_id"]] == split
        )
        for split in SPLITS
    }
    counts["exported"] = n_clean  # factual clean samples
    counts["no_route"] = no_route
    counts["counterfactual"] = {
        "train": len(extra),
        "by_style": {st: sum(1 for s in extra if s["style"] == st) for st in STYLES},
    }
    counts["recovery"] = {
        "instances": len(recovery_rows),
        "left_out": 0 if recovery else len(recovery_rows),
        "not_kept": rec_counts["not_kept"],
        "rejected": rec_counts["rejected"],
        "no_image": rec_counts["no_image"],
        "not_train": len(rec_selected) - len(rec_train),
        "ambiguous": len(rec_ambiguous),
        "train": len(rec_samples),
        "by_style": {st: sum(1 for s in rec_samples if s["style"] == st) for st in STYLES},
        "counterfactual": sum(1 for s in extra if s["recovery"]),
    }
    counts.update({split: len(by_split[split]) for split in SPLITS})
    # Table II of the factual clean training samples (after the ambiguity filter) beside the
    # paper's: what the training set says about each style (docs/dataset.md)
    counts["table_ii_train"] = table_ii(
        row for s, row in zip(samples[:n_clean], kept_rows, strict=True) if s["split"] == "train"
    )
    scenario_sources = _traffic_sources(store, kept_rows)
    summary: dict[str, Any] = {
        "settings": {
            "data_dir": str(data_dir),
            "view": view,
            "horizon": horizon,
            "ratios": [float(r) for r in ratios],
            "seed": int(seed),
            "include_all": bool(include_all),
            "n_rejects": len(rejects),
            "held_out_eval": bool(held_out_eval),
            "split_by": split_by,
            "drop_ambiguous": [sp for sp in SPLITS if sp in drop_ambiguous],
            "counterfactual": bool(counterfactual),
            "recovery": bool(recovery),
            "recovery_unfiltered": bool(recovery_unfiltered),
            "ambiguity_tol": float(ambiguity_tol),
            "route": has_route_section(template),
            "hf": bool(hf),
        },
        "route_failures": route_failures,
        "counts": counts,
        "split_report": split_report(kept_rows, assignment, synthetic),
        "source_report": source_report(kept_rows, assignment, scenario_sources, synthetic),
        "scenario_sources": scenario_sources,  # per-source metrics of the evaluation
        "scenarios": {
            split: sorted(sid for sid, name in assignment.items() if name == split)
            for split in SPLITS
        },
        "files": {
            "llava": {split: llava_path(out_dir, split).name for split in SPLITS},
            "hf": {split: f"{HF_DIR}/{split}.parquet" for split in SPLITS} if hf else None,
            "llamafactory": f"{LLAMAFACTORY_DIR}/dataset_info.json",
            "images": IMAGES_DIR,
        },
        "template": template.to_dict(),
    }
    atomic_write_json(out_dir / META_NAME, summary)
    return {
        k: v for k, v in summary.items() if k not in ("scenarios", "template", "scenario_sources")
    }


def _with_routes(
    data_dir: Path,
    selected: list[tuple[dict[str, Any], str]],
    rec_selected: list[tuple[dict[str, Any], str]],
    workers: int,
    on_progress: Callable[[int, int], None] | None,
) -> tuple[list, list, int, dict[str, str]]:
    """``selected`` and ``rec_selected`` with ``row["route"]`` set (``dataset.route_rows``),
    without the rows that got none; their number and the scenarios' reasons."""
    from stylevla.dataset.route_rows import route_by_instance

    routes, failures = route_by_instance(
        data_dir,
        [row for row, _ in [*selected, *rec_selected]],
        workers=workers,
        on_progress=on_progress,
    )

    def attach(pairs: list[tuple[dict[str, Any], str]]) -> list[tuple[dict[str, Any], str]]:
        return [
            ({**row, "route": routes[row["instance_id"]]}, src)
            for row, src in pairs
            if row["instance_id"] in routes
        ]

    with_route, rec_with_route = attach(selected), attach(rec_selected)
    missing = len(selected) + len(rec_selected) - len(with_route) - len(rec_with_route)
    return with_route, rec_with_route, missing, failures


def _without_ambiguous(
    samples: list[dict[str, Any]],
    pairs: list[tuple[dict[str, Any], str]],
    drop_ambiguous: Sequence[str],
    tol: float,
) -> tuple[list[dict[str, Any]], list[tuple[dict[str, Any], str]], set[str]]:
    """``samples`` and their parallel (row, image source) ``pairs`` without the ambiguous
    samples of the splits in ``drop_ambiguous`` (``dataset.ambiguity.is_ambiguous`` at ``tol``),
    and the dropped ids."""
    ambiguous = {
        s["id"] for s in samples if s["split"] in drop_ambiguous and is_ambiguous(s["gaps"], tol)
    }
    keep = [i for i, s in enumerate(samples) if s["id"] not in ambiguous]
    return [samples[i] for i in keep], [pairs[i] for i in keep], ambiguous


def _traffic_sources(store: DatasetStore, rows: Sequence[Mapping[str, Any]]) -> dict[str, str]:
    """Scenario id -> traffic source (``dataset.stats.scenario_origins``)."""
    from stylevla.dataset.stats import scenario_origins

    pairs = {(r["scenario_id"], r.get("source") or "") for r in rows}
    return {sid: o[0] for sid, o in scenario_origins(store.load_manifest(), pairs).items()}


def _write_style_filters(out_dir: Path, train: Sequence[Mapping[str, Any]], seed: int) -> None:
    """Per-style MCD Gaussians fitted on the training split's answers, at the answers' 2 Hz.

    The evaluation scores a prediction's style adherence under these: a model answer has only the
    0.5 s states, so the ground truth is featurised the same way (not at the planner's 0.1 s).
    """
    from stylevla.dataset.conformance import fit_filters, save_filters
    from stylevla.dataset.features import trajectory_features
    from stylevla.dataset.instance import CONFORMANCE_THRESHOLD
    from stylevla.kinematics import FUTURE_DT

    by_style: dict[str, list[np.ndarray]] = {}
    for s in train:
        states = np.asarray(s["eval"]["style_futures"][s["style"]], dtype=float)
        feats = trajectory_features(states[:, 2], states[:, 3], FUTURE_DT)
        by_style.setdefault(s["style"], []).append(feats)
    if not by_style:
        return
    filters = fit_filters({k: np.stack(v) for k, v in by_style.items()}, seed=seed)
    save_filters(out_dir / STYLE_FILTERS_NAME, filters, CONFORMANCE_THRESHOLD)
