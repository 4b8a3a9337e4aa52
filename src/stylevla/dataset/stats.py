"""Dataset statistics: the paper's Table II, style separability, episodes and failures.

``dataset_stats`` reads a dataset folder and returns plain dicts (JSON-ready); ``format_stats``
turns them into rich tables and ``print_stats`` prints them. Everything tolerates an empty
dataset and a dataset whose ``conformance``/``kept`` are not filled yet (then only the "all
instances" view exists).

Table II per style (means over instances): samples (count, % of the view's total), average
velocity (mean of the ``future`` v column), RMS acceleration (RMS of the ``future`` a column),
RMS jerk (``features`` j_rms) and path length (along the ``future`` x, y from the ego origin).

Views: all instances, the conformance-kept ones (S > threshold, the paper's filter), the
unambiguous kept ones — kept and not ambiguous (``dataset.ambiguity``: every other style's choice
within 0.3 m ADE of this one's), which is what ``stylevla export`` trains on by default — and the
unambiguous ones of all instances, what ``export --all`` trains on (the paper's stated intent of
its filter, "ambiguous samples in which kinematics do not clearly reflect the assigned style",
without the conformance score).

Separability, per unordered style pair (A, B): over all states where both choices are known,
i.e. instances of style A (their ``style_gap[B]``) and of style B (their ``style_gap[A]``), the
share where both styles chose the same trajectory (gap < ``SAME_CHOICE_TOL``) and the mean ADE;
over all states and over the unambiguous ones (where some style's choice differs: the states a
training set after the ambiguity filter consists of).
"""

from __future__ import annotations

import itertools
import os
import re
from collections import Counter
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
from rich.console import Console
from rich.table import Table
from rich.text import Text

from stylevla.dataset.ambiguity import AMBIGUITY_ADE_M, ambiguous_mask
from stylevla.dataset.instance import FEATURE_NAMES, STATE_COLUMNS
from stylevla.dataset.store import DatasetStore
from stylevla.styles import STYLES

#: Two styles "choose the same trajectory" when the ADE between their choices is below this.
SAME_CHOICE_TOL = 1e-6
_COLUMNS = [
    "scenario_id",
    "source",
    "style",
    "future",
    "features",
    "style_gap",
    "conformance",
    "kept",
    "recovery",
]
_J_RMS = FEATURE_NAMES.index("j_rms")
_NS = len(STATE_COLUMNS)
_IX, _IY, _IV, _IA = (STATE_COLUMNS.index(c) for c in ("x", "y", "v", "a"))
TABLE_METRICS = ("avg_velocity", "rms_accel", "rms_jerk", "path_length")


def _ordered(styles: Any) -> list[str]:
    styles = set(styles)
    return [s for s in STYLES if s in styles] + sorted(s for s in styles if s not in STYLES)


def _future_metrics(future: pa.ChunkedArray) -> dict[str, np.ndarray]:
    """Per-instance mean v, RMS a and path length (from the origin) of ``future``; NaN where
    the future is null, empty or malformed."""
    arr = future.combine_chunks() if isinstance(future, pa.ChunkedArray) else future
    n = len(arr)
    out = {k: np.full(n, np.nan) for k in ("avg_velocity", "rms_accel", "path_length")}
    if n == 0:
        return out
    counts = pc.fill_null(pc.list_value_length(arr), 0).to_numpy(zero_copy_only=False)
    inner = pc.list_flatten(arr)
    inner_len = pc.fill_null(pc.list_value_length(inner), 0).to_numpy(zero_copy_only=False)
    row = np.repeat(np.arange(n), counts)
    bad_rows = np.zeros(n, dtype=bool)
    np.logical_or.at(bad_rows, row, inner_len != _NS)
    good_state = ~bad_rows[row]
    if not good_state.any():
        return out
    values = pc.list_flatten(inner.filter(pa.array(good_state))).to_numpy(zero_copy_only=False)
    states = values.astype(np.float64).reshape(-1, _NS)
    row = row[good_state]
    k = np.bincount(row, minlength=n).astype(np.float64)
    has = k > 0
    with np.errstate(invalid="ignore", divide="ignore"):
        v_mean = np.bincount(row, weights=states[:, _IV], minlength=n) / k
        a_ms = np.bincount(row, weights=states[:, _IA] ** 2, minlength=n) / k
    xy = states[:, [_IX, _IY]]
    first = np.r_[True, row[1:] != row[:-1]]
    prev = np.vstack([np.zeros((1, 2)), xy[:-1]])
    prev[first] = 0.0
    seg = np.hypot(*(xy - prev).T)
    length = np.bincount(row, weights=seg, minlength=n)
    out["avg_velocity"] = np.where(has, v_mean, np.nan)
    out["rms_accel"] = np.where(has, np.sqrt(a_ms), np.nan)
    out["path_length"] = np.where(has, length, np.nan)
    return out


def _j_rms(features: pa.ChunkedArray) -> np.ndarray:
    rows = features.to_pylist()
    return np.array(
        [
            np.nan if r is None or len(r) <= _J_RMS or r[_J_RMS] is None else float(r[_J_RMS])
            for r in rows
        ],
        dtype=np.float64,
    )


def _nanmean(x: np.ndarray) -> float | None:
    x = x[np.isfinite(x)]
    return float(x.mean()) if len(x) else None


def _table_rows(
    styles: np.ndarray, metrics: dict[str, np.ndarray], mask: np.ndarray
) -> dict[str, dict[str, Any]]:
    total = int(mask.sum())
    rows: dict[str, dict[str, Any]] = {}
    for s in _ordered(styles[mask]):
        m = mask & (styles == s)
        count = int(m.sum())
        rows[s] = {
            "samples": count,
            "pct": 100.0 * count / total if total else 0.0,
            **{k: _nanmean(metrics[k][m]) for k in TABLE_METRICS},
        }
    return rows


def table_ii(rows: Iterable[Mapping[str, Any]]) -> dict[str, dict[str, Any]]:
    """Table II per style of planning-instance rows (their ``style``, ``future`` and
    ``features``), with the same functions as the folder's views: e.g. of the rows an export
    puts into its training split."""
    rows = list(rows)
    styles = np.asarray([str(r.get("style")) for r in rows], dtype=str)
    future = pa.array([r.get("future") for r in rows], type=pa.list_(pa.list_(pa.float64())))
    metrics = _future_metrics(future)
    metrics["rms_jerk"] = _j_rms(pa.chunked_array([pa.array([r.get("features") for r in rows])]))
    return _table_rows(styles, metrics, np.ones(len(rows), dtype=bool))


def _separability(
    styles: np.ndarray, gaps: dict[str, np.ndarray], mask: np.ndarray
) -> list[dict[str, Any]]:
    out = []
    present = _ordered(styles[mask])
    for a, b in itertools.combinations(present, 2):
        vals = []
        for own, other in ((a, b), (b, a)):
            if other in gaps:
                g = gaps[other][mask & (styles == own)]
                vals.append(g[np.isfinite(g)])
        g = np.concatenate(vals) if vals else np.zeros(0)
        out.append(
            {
                "styles": [a, b],
                "n_states": len(g),
                "same_choice_share": float(np.mean(g < SAME_CHOICE_TOL)) if len(g) else None,
                "mean_ade": float(g.mean()) if len(g) else None,
            }
        )
    return out


def _episodes(manifest: dict[str, Any]) -> dict[str, Any] | None:
    scenarios = manifest.get("scenarios") or {}
    if not scenarios:
        return None
    status = Counter(str(v.get("status", "?")) for v in scenarios.values())
    every = [e for v in scenarios.values() for e in (v.get("episodes") or [])]
    episodes = [e for e in every if not e.get("recovery")]
    recovery = [e for e in every if e.get("recovery")]
    extra = {}
    if recovery:  # build --recovery K: its rollouts counted apart from the clean ones
        extra["recovery"] = {
            "n_episodes": len(recovery),
            "steps": int(sum(int(e.get("steps") or 0) for e in recovery)),
            "by_end_reason": dict(
                Counter(str(e.get("end_reason", "?")) for e in recovery).most_common()
            ),
        }
    return {
        **extra,
        "scenarios": dict(sorted(status.items())),
        "n_episodes": len(episodes),
        "steps": int(sum(int(e.get("steps") or 0) for e in episodes)),
        "without_road_boundary": sum(1 for e in episodes if e.get("road_boundary_error")),
        "by_end_reason": dict(
            Counter(str(e.get("end_reason", "?")) for e in episodes).most_common()
        ),
        "by_style": {
            s: c
            for s in _ordered({str(e.get("style", "?")) for e in episodes})
            for c in [sum(1 for e in episodes if str(e.get("style", "?")) == s)]
        },
    }


_NUMBER = re.compile(r"\d+(\.\d+)?")


def reason_kind(reason: str) -> str:
    """A skip reason without what names one file (ids, numbers, paths): the group it counts in.

    ``no usable planning problem (problem 801: no route ...)`` counts as ``no route ...``, so
    that a file and a single planning problem skipped for the same cause group together.
    """
    text = str(reason)
    m = re.match(r"no usable planning problem \(problem \d+: (.*)\)$", text)
    if m and "; problem " not in m.group(1):
        text = m.group(1)
    for prefix in ("duplicate: same content", "duplicate: scenario id"):
        if text.startswith(prefix):
            return prefix
    text = re.sub(r"(/[^\s,;()]+)+", "PATH", text)
    text = re.sub(r"\b(obstacle|lanelet|problem|planning problem) -?\d+", r"\1 N", text)
    text = _NUMBER.sub("N", text)
    return text[:200]


def _files(store: DatasetStore, manifest: dict[str, Any]) -> dict[str, Any]:
    """Files planned (with and without instances) and skipped, by reason group.

    The manifest says what is planned; ``failures.jsonl`` also holds the arguments skipped
    before planning (duplicates) and single planning problems. A file planned on a rerun after
    failing before counts as planned; a file's latest reason counts once.
    """
    scenarios = manifest.get("scenarios") or {}
    done = {str(v.get("file")) for v in scenarios.values() if v.get("status") == "done"}
    no_instance: Counter = Counter()
    for v in scenarios.values():
        if v.get("status") == "done" and not v.get("n_instances"):
            ends = sorted({str(e.get("end_reason")) for e in v.get("episodes") or []})
            no_instance["/".join(ends) or "no episode"] += 1
    skipped: dict[str, str] = {}
    problems: dict[str, str] = {}
    for entry in store.load_failures():
        name, reason = str(entry.get("file", "")), str(entry.get("reason", ""))
        file, _, problem = name.partition("#planning_problem=")
        if problem:
            problems[name] = reason
        elif file not in done:
            skipped[file] = reason
    for v in scenarios.values():
        if v.get("status") == "failed":
            skipped[str(v.get("file"))] = str(v.get("reason", ""))
    return {
        "planned": len(done),
        "planned_without_instances": dict(no_instance.most_common()),
        "skipped": len(skipped),
        "skipped_by_reason": dict(Counter(reason_kind(r) for r in skipped.values()).most_common()),
        "problems_skipped_by_reason": dict(
            Counter(
                reason_kind(r) for k, r in problems.items() if k.partition("#")[0] in done
            ).most_common()
        ),
    }


def _by_group(
    groups: np.ndarray, styles: np.ndarray, kept: np.ndarray, filtered: bool, sids: np.ndarray
) -> dict[str, dict[str, Any]]:
    """Per group: scenarios, instances, kept (and %), instances per style."""
    out: dict[str, dict[str, Any]] = {}
    for g in sorted(set(groups.tolist()), key=lambda g: (-int((groups == g).sum()), g)):
        m = groups == g
        n = int(m.sum())
        out[g] = {
            "scenarios": len(set(sids[m].tolist())),
            "instances": n,
            "kept": int(kept[m].sum()) if filtered else None,
            "kept_pct": 100.0 * float(kept[m].mean()) if filtered and n else None,
            "styles": {s: int((m & (styles == s)).sum()) for s in _ordered(styles[m])},
        }
    return out


def scenario_origins(
    manifest: dict[str, Any], scenarios: Iterable[tuple[str, str]]
) -> dict[str, tuple[str, str]]:
    """Traffic source and country (``scenarios.origin``) of each (scenario id, instance
    ``source``) pair: the source group from the ``source_attribute`` the manifest records per
    scenario (``unknown`` for a folder built before it was recorded), ``synthetic`` for
    generated scenarios."""
    from stylevla.scenarios.origin import country, traffic_source

    attr = {
        str(v.get("scenario_id")): v.get("source_attribute")
        for v in (manifest.get("scenarios") or {}).values()
        if v.get("status") == "done"
    }
    out: dict[str, tuple[str, str]] = {}
    for sid, source in scenarios:
        if sid in out:
            continue
        synthetic = source == "synthetic"
        a = attr.get(sid)
        group = traffic_source(a, synthetic) if a is not None or synthetic else "unknown"
        out[sid] = (group, country(sid))
    return out


def _origins(
    manifest: dict[str, Any], sids: np.ndarray, sources: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Traffic source and country of every instance (``scenario_origins``)."""
    of = scenario_origins(manifest, zip(sids.tolist(), sources.tolist(), strict=True))
    src = np.asarray([of[sid][0] for sid in sids.tolist()], dtype=object)
    ctry = np.asarray([of[sid][1] for sid in sids.tolist()], dtype=object)
    return src, ctry


def dataset_stats(data_dir: str | os.PathLike[str]) -> dict[str, Any]:
    """All statistics of a dataset folder as JSON-ready dicts.

    Keys: ``n_instances``, ``n_shards``, ``n_scenarios``, ``filtered`` (whether conformance is
    filled), ``n_kept`` (None if not filtered), ``threshold`` (from filter.json, or None),
    ``n_ambiguous`` (all instances), ``n_unambiguous_kept`` (None if not filtered),
    ``n_unambiguous`` (of all instances), ``ambiguity_tol``, ``table`` = {"all": {style: row},
    "kept": {style: row} | None, "unambiguous": {style: row} | None, "unambiguous_all":
    {style: row}}, ``kept_pct`` = {style: %} (None if not filtered), ``separability`` =
    {"all": [...], "kept": [...] | None, "unambiguous": [...]},
    ``episodes`` (None if the manifest lists no scenarios), ``n_failures``, ``files`` (planned,
    planned without instances by end reason, skipped by reason group: ``_files``) and
    ``by_source`` / ``by_country`` (``_by_group`` rows per traffic source and country,
    ``scenarios.origin``).
    A row is ``{samples, pct, avg_velocity, rms_accel, rms_jerk, path_length}``.
    """
    store = DatasetStore(data_dir)
    table = store.read_instances(columns=_COLUMNS)
    n = table.num_rows
    styles = np.asarray(["?" if s is None else s for s in table["style"].to_pylist()], dtype=str)
    metrics = _future_metrics(table["future"])
    metrics["rms_jerk"] = _j_rms(table["features"])
    filtered = n > 0 and table["conformance"].null_count < n
    kept = pc.fill_null(table["kept"], False).to_numpy(zero_copy_only=False).astype(bool)
    everything = np.ones(n, dtype=bool)

    gap_struct = table["style_gap"].combine_chunks()
    gaps: dict[str, np.ndarray] = {}
    for i in range(gap_struct.type.num_fields):
        name = gap_struct.type.field(i).name
        col = pc.struct_field(gap_struct, [i])
        gaps[name] = pc.fill_null(col, np.nan).to_numpy(zero_copy_only=False).astype(float)
    if gap_struct.null_count:
        valid = gap_struct.is_valid().to_numpy(zero_copy_only=False)
        for g in gaps.values():
            g[~valid] = np.nan

    matrix = np.full((n, len(gaps)), np.nan)
    for j, (name, g) in enumerate(gaps.items()):
        matrix[:, j] = np.where(styles == name, np.nan, g)  # a style's gap to itself is no gap
    ambiguous = ambiguous_mask(matrix, AMBIGUITY_ADE_M) if n else np.zeros(0, dtype=bool)

    threshold = None
    if store.filter_path.exists():
        from stylevla.dataset.conformance import load_filters

        try:
            threshold = load_filters(store.filter_path)[1]
        except (ValueError, KeyError):
            threshold = None

    manifest = store.load_manifest()
    sids = np.asarray(table["scenario_id"].to_pylist(), dtype=object)
    sources = np.asarray(
        ["" if x is None else x for x in table["source"].to_pylist()], dtype=object
    )
    origin_source, origin_country = _origins(manifest, sids, sources)

    kept_pct = None
    if filtered:
        kept_pct = {
            s: 100.0 * float(kept[styles == s].mean())
            for s in _ordered(styles)
            if (styles == s).any()
        }
    return {
        "data_dir": str(store.data_dir),
        "n_instances": n,
        "n_shards": len(list(store.iter_shards())),
        "n_scenarios": len(set(table["scenario_id"].to_pylist())) if n else 0,
        "filtered": bool(filtered),
        "n_kept": int(kept.sum()) if filtered else None,
        "threshold": threshold,
        "n_ambiguous": int(ambiguous.sum()),
        "n_unambiguous_kept": int((kept & ~ambiguous).sum()) if filtered else None,
        "n_unambiguous": int((~ambiguous).sum()),
        "ambiguity_tol": AMBIGUITY_ADE_M,
        "table": {
            "all": _table_rows(styles, metrics, everything),
            "kept": _table_rows(styles, metrics, kept) if filtered else None,
            "unambiguous": _table_rows(styles, metrics, kept & ~ambiguous) if filtered else None,
            "unambiguous_all": _table_rows(styles, metrics, ~ambiguous),
        },
        "kept_pct": kept_pct,
        "separability": {
            "all": _separability(styles, gaps, everything),
            "kept": _separability(styles, gaps, kept) if filtered else None,
            "unambiguous": _separability(styles, gaps, ~ambiguous),
        },
        "episodes": _episodes(manifest),
        **_recovery_counts(table, kept, filtered),
        "n_failures": len(store.load_failures()),
        "files": _files(store, manifest),
        "by_source": _by_group(origin_source, styles, kept, filtered, sids),
        "by_country": _by_group(origin_country, styles, kept, filtered, sids),
    }


def _recovery_counts(table, kept: np.ndarray, filtered: bool) -> dict[str, Any]:
    """``n_recovery`` and ``n_recovery_kept``: instances of recovery rollouts (``build
    --recovery``; included in every other count and table), only where the dataset has some."""
    rec = np.asarray(table["recovery"].to_pylist(), dtype=bool)
    if not rec.any():
        return {}
    return {
        "n_recovery": int(rec.sum()),
        "n_recovery_kept": int((rec & kept).sum()) if filtered else None,
    }


def _f(x: float | None, digits: int) -> str:
    return "–" if x is None else f"{x:.{digits}f}"


_MISSING = object()


def _pair(kept: Any, all_: Any, digits: int) -> str:
    return _f(all_, digits) if kept is _MISSING else f"{_f(kept, digits)} ({_f(all_, digits)})"


_METRIC_HEAD = {
    "avg_velocity": ("Avg velocity", "m/s", 2),
    "rms_accel": ("RMS accel", "m/s²", 3),
    "rms_jerk": ("RMS jerk", "m/s³", 3),
    "path_length": ("Path length", "m", 2),
}


def _style_table(title: str, rows: dict[str, dict[str, Any]]) -> Table:
    """One Table II view: samples and the Table II metrics per style."""
    u = Table(title=title)
    u.add_column("Style")
    u.add_column("Samples (%)", justify="right")
    for key in TABLE_METRICS:
        name, unit, _ = _METRIC_HEAD[key]
        u.add_column(f"{name} ({unit})", justify="right")
    for s, row in rows.items():
        u.add_row(
            s.capitalize(),
            f"{row['samples']} ({row['pct']:.1f}%)",
            *(_f(row[key], _METRIC_HEAD[key][2]) for key in TABLE_METRICS),
        )
    return u


def format_stats(stats: dict[str, Any]) -> list[Table | Text]:
    """Rich renderables for ``dataset_stats`` output: Table II, separability, episodes."""
    out: list[Table | Text] = []
    n = stats["n_instances"]
    if n == 0:
        out.append(Text(f"No planning instances in {stats['data_dir']}/instances.", style="yellow"))
    else:
        filtered = stats["filtered"]
        head = f"{n} instances, {stats['n_scenarios']} scenarios, {stats['n_shards']} shards; " + (
            f"kept {stats['n_kept']} ({100.0 * stats['n_kept'] / n:.1f}%)"
            + (f" at S > {stats['threshold']:g}" if stats["threshold"] is not None else "")
            if filtered
            else "conformance not filled yet (run the filter); showing all instances"
        )
        out.append(Text(head))
        title = "Table II: kept (all) instances by style" if filtered else "Instances by style"
        t = Table(title=title)
        t.add_column("Style")
        if filtered:
            t.add_column("Kept (% of kept)", justify="right")
            t.add_column("All (% of all)", justify="right")
            t.add_column("Kept % of style", justify="right")
        else:
            t.add_column("Samples (%)", justify="right")
        for key in TABLE_METRICS:
            name, unit, _ = _METRIC_HEAD[key]
            t.add_column(f"{name} ({unit})", justify="right")
        all_rows, kept_rows = stats["table"]["all"], stats["table"]["kept"] or {}
        for s, row in all_rows.items():
            krow = kept_rows.get(s, {"samples": 0, "pct": 0.0} | dict.fromkeys(TABLE_METRICS))
            samples = f"{row['samples']} ({row['pct']:.1f}%)"
            cells = [s.capitalize()]
            if filtered:
                cells += [
                    f"{krow['samples']} ({krow['pct']:.1f}%)",
                    samples,
                    f"{stats['kept_pct'].get(s, 0.0):.1f}",
                ]
            else:
                cells.append(samples)
            for key in TABLE_METRICS:
                digits = _METRIC_HEAD[key][2]
                cells.append(_pair(krow[key] if filtered else _MISSING, row[key], digits))
            t.add_row(*cells)
        out.append(t)
        tol = stats["ambiguity_tol"]
        for key, title in (
            ("unambiguous", f"unambiguous kept instances ({stats.get('n_unambiguous_kept')}; "),
            ("unambiguous_all", f"unambiguous instances ({stats.get('n_unambiguous')}; "
             "the training set of export --all; "),
        ):  # fmt: skip
            rows = stats["table"].get(key)
            if rows is not None:
                out.append(
                    _style_table(
                        f"Table II: {title}some other style's choice ≥ {tol:g} m ADE away)", rows
                    )
                )
        out.append(
            Text(
                f"ambiguous (every style's choice within {stats['ambiguity_tol']:g} m ADE): "
                f"{stats['n_ambiguous']} of {n} instances ({100.0 * stats['n_ambiguous'] / n:.1f}%)"
            )
        )

        sep = Table(title="Style separability (all instances; unambiguous ones)")
        sep.add_column("Styles")
        sep.add_column("States", justify="right")
        sep.add_column("Same choice %", justify="right")
        sep.add_column("Mean ADE (m)", justify="right")
        sep.add_column("Same choice %, unambiguous", justify="right")
        unamb_sep = {tuple(p["styles"]): p for p in stats["separability"].get("unambiguous") or []}
        for p in stats["separability"]["all"]:
            share = p["same_choice_share"]
            u_share = unamb_sep.get(tuple(p["styles"]), {}).get("same_choice_share")
            sep.add_row(
                " / ".join(p["styles"]),
                str(p["n_states"]),
                "–" if share is None else f"{100 * share:.1f}",
                _f(p["mean_ade"], 3),
                "–" if u_share is None else f"{100 * u_share:.1f}",
            )
        if stats["separability"]["all"]:
            out.append(sep)

    ep = stats.get("episodes")
    if ep:
        e = Table(title="Episodes")
        e.add_column("Item")
        e.add_column("Count", justify="right")
        for k, v in ep["scenarios"].items():
            e.add_row(f"scenarios {k}", str(v))
        e.add_row("episodes", str(ep["n_episodes"]))
        e.add_row("planning steps", str(ep["steps"]))
        for k, v in ep["by_style"].items():
            e.add_row(f"episodes {k}", str(v))
        for k, v in ep["by_end_reason"].items():
            e.add_row(f"end: {k}", str(v))
        if ep.get("recovery"):
            rec = ep["recovery"]
            e.add_row("recovery episodes", str(rec["n_episodes"]))
            e.add_row("recovery planning steps", str(rec["steps"]))
            for k, v in rec["by_end_reason"].items():
                e.add_row(f"recovery end: {k}", str(v))
        if "n_recovery" in stats:
            e.add_row(
                "recovery instances (kept)", f"{stats['n_recovery']} ({stats['n_recovery_kept']})"
            )
        e.add_row("without the off-road check (no road boundary)", str(ep["without_road_boundary"]))
        out.append(e)
    for key, title in (("by_source", "traffic source"), ("by_country", "country")):
        groups = stats.get(key) or {}
        if not groups:
            continue
        g = Table(title=f"Instances by {title}")
        g.add_column(title.capitalize())
        for col in ("Scenarios", "Instances", "Kept (%)", *(s.capitalize() for s in STYLES)):
            g.add_column(col, justify="right")
        for name, row in groups.items():
            kept = "–" if row["kept"] is None else f"{row['kept']} ({row['kept_pct']:.1f}%)"
            g.add_row(
                name,
                str(row["scenarios"]),
                str(row["instances"]),
                kept,
                *(str(row["styles"].get(s, 0)) for s in STYLES),
            )
        out.append(g)
    files = stats.get("files")
    if files and (files["planned"] or files["skipped"]):
        f = Table(title="Files")
        f.add_column("Files")
        f.add_column("Count", justify="right")
        f.add_row("planned", str(files["planned"]))
        for k, v in files["planned_without_instances"].items():
            f.add_row(f"  planned, no instance (episodes end: {k})", str(v))
        f.add_row("skipped", str(files["skipped"]))
        for k, v in files["skipped_by_reason"].items():
            f.add_row(f"  {k}", str(v))
        for k, v in files["problems_skipped_by_reason"].items():
            f.add_row(f"planning problem skipped (file planned): {k}", str(v))
        out.append(f)
    out.append(Text(f"Failures (failures.jsonl): {stats['n_failures']}"))
    return out


def print_stats(data_dir: str | os.PathLike[str], console: Console | None = None) -> dict[str, Any]:
    """Compute, print and return ``dataset_stats(data_dir)``."""
    console = console or Console()
    stats = dataset_stats(data_dir)
    for item in format_stats(stats):
        console.print(item)
    return stats
