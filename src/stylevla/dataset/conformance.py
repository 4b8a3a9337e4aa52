"""The paper's Stage-2 filter: per-style MCD Gaussians and a χ² conformance score.

For each style k the feature vectors ``f`` (``FEATURE_NAMES``) of all raw instances labelled k
are fitted with a Gaussian N(μ_k, Σ_k) by the Minimum Covariance Determinant estimator
(``sklearn.covariance.MinCovDet``), which fits the densest subset and so ignores outliers. An
instance's conformance is ``S = 100 · (1 − χ²_cdf(D², 6))`` with D² its squared Mahalanobis
distance under its own style's Gaussian; it is kept when ``S > threshold`` (80 in the paper).

Degenerate inputs do not crash: non-finite rows are ignored by the fit (and score 0); constant
features are left out of the MCD and get zero variance; with too few samples (n ≤ 6), or when the
MCD cannot find a support with non-zero covariance, the empirical mean/covariance are used; and a
covariance that is (near) singular gets a diagonal ridge scaled to the feature variances so that
its inverse exists. ``StyleFilter.method`` and ``.ridge`` say which of these happened.

``apply_filter`` fits, writes ``filter.json`` and fills ``conformance``/``kept`` in every shard;
``refilter`` reuses ``filter.json`` to change the threshold without refitting or replanning.
Both are deterministic: with an unchanged fit the shards are rewritten byte-identically.
"""

from __future__ import annotations

import json
import os
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
from scipy.stats import chi2

from stylevla.dataset.instance import CONFORMANCE_THRESHOLD, FEATURE_NAMES
from stylevla.dataset.store import (
    DatasetStore,
    atomic_write_bytes,
    atomic_write_json,
    table_to_parquet_bytes,
)
from stylevla.styles import STYLES

N_FEATURES = len(FEATURE_NAMES)
#: Relative size of the ridge added to a singular covariance (times each feature's variance).
RIDGE_REL = 1e-6
#: Floor of the ridge scale for features that are constant over all samples.
RIDGE_ABS = 1e-12
#: Smallest eigenvalue of the variance-normalised covariance accepted without a ridge.
MIN_EIG_REL = 1e-10
#: Support fractions tried when the MCD's default support has zero covariance.
_RETRY_SUPPORT = (0.75, 0.9)
FILTER_FORMAT_VERSION = 1


@dataclass(frozen=True, eq=False)
class StyleFilter:
    """The fitted Gaussian of one style.

    ``mean`` (6,) and ``cov`` (6, 6) are what scoring uses (the ridge, if any, is already in
    ``cov``); ``n_fit`` is the number of finite samples fitted, ``n_ignored`` the non-finite ones
    left out, ``support_fraction`` the share of the fitted samples in the MCD support (1.0 for
    the empirical fallback), ``method`` how it was fitted (``"mcd"``, ``"mcd(support=0.75)"``,
    ``"empirical (...)"``, ``"empty"``; ``"+ridge"`` appended when a ridge was added) and
    ``ridge`` (6,) the diagonal added.
    """

    style: str
    mean: np.ndarray
    cov: np.ndarray
    n_fit: int
    support_fraction: float
    method: str = "mcd"
    ridge: np.ndarray = field(default_factory=lambda: np.zeros(N_FEATURES))
    n_ignored: int = 0

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, StyleFilter):
            return NotImplemented
        return (
            self.style == other.style
            and np.array_equal(self.mean, other.mean)
            and np.array_equal(self.cov, other.cov)
            and self.n_fit == other.n_fit
            and self.support_fraction == other.support_fraction
            and self.method == other.method
            and np.array_equal(self.ridge, other.ridge)
            and self.n_ignored == other.n_ignored
        )

    __hash__ = None  # type: ignore[assignment]

    def to_json(self) -> dict[str, Any]:
        """JSON-ready dict (floats round-trip exactly through ``json``)."""
        return {
            "mean": [float(x) for x in self.mean],
            "cov": [[float(x) for x in row] for row in self.cov],
            "n": int(self.n_fit),
            "n_ignored": int(self.n_ignored),
            "method": self.method,
            "support_fraction": float(self.support_fraction),
            "ridge": [float(x) for x in self.ridge],
        }

    @classmethod
    def from_json(cls, style: str, obj: dict[str, Any]) -> StyleFilter:
        """Inverse of ``to_json``."""
        mean = np.asarray(obj["mean"], dtype=np.float64)
        cov = np.asarray(obj["cov"], dtype=np.float64)
        if mean.shape != (N_FEATURES,) or cov.shape != (N_FEATURES, N_FEATURES):
            raise ValueError(f"filter for {style!r}: bad shapes {mean.shape}, {cov.shape}")
        return cls(
            style=style,
            mean=mean,
            cov=cov,
            n_fit=int(obj["n"]),
            support_fraction=float(obj.get("support_fraction", 1.0)),
            method=str(obj.get("method", "mcd")),
            ridge=np.asarray(obj.get("ridge", np.zeros(N_FEATURES)), dtype=np.float64),
            n_ignored=int(obj.get("n_ignored", 0)),
        )


# --------------------------------------------------------------------------- fitting
def _empirical(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    mean = x.mean(axis=0)
    cov = np.cov(x, rowvar=False, ddof=1) if len(x) > 1 else np.zeros((x.shape[1],) * 2)
    return mean, np.atleast_2d(cov)


def _mcd(
    x: np.ndarray, seed: int, support_fraction: float | None
) -> tuple[np.ndarray, np.ndarray, float, str]:
    """MCD of ``x`` (non-constant columns only).

    When the support has zero covariance (e.g. most rows identical: an ego standing still),
    larger support fractions are tried, then the empirical estimate.
    """
    from sklearn.covariance import MinCovDet

    errors = []
    first = (support_fraction,)
    retries = tuple(f for f in _RETRY_SUPPORT if support_fraction is None or f > support_fraction)
    for support in (*first, *retries):
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                mcd = MinCovDet(random_state=seed, support_fraction=support).fit(x)
        except (ValueError, np.linalg.LinAlgError) as exc:
            errors.append(str(exc))
            continue
        cov = np.asarray(mcd.covariance_, dtype=np.float64)
        mean = np.asarray(mcd.location_, dtype=np.float64)
        if not (np.all(np.isfinite(cov)) and np.all(np.isfinite(mean))):
            errors.append("non-finite MCD estimate")
            continue
        method = "mcd" if support is None else f"mcd(support={support:g})"
        return mean, cov, float(np.mean(mcd.support_)), method
    mean, cov = _empirical(x)
    return mean, cov, 1.0, f"empirical (MCD failed: {errors[-1] if errors else '?'})"


def _regularise(cov: np.ndarray, scale: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Add a diagonal ridge ``RIDGE_REL * scale`` (growing ×10) until ``cov`` is well posed."""
    cov = 0.5 * (cov + cov.T)
    ridge = np.zeros(len(scale))
    norm = 1.0 / np.sqrt(scale)
    for k in range(12):
        test = (cov + np.diag(ridge)) * np.outer(norm, norm)
        try:
            ok = np.linalg.eigvalsh(test).min() > MIN_EIG_REL
            if ok:
                np.linalg.cholesky(cov + np.diag(ridge))
        except np.linalg.LinAlgError:
            ok = False
        if ok:
            break
        ridge = RIDGE_REL * (10.0**k) * scale
    return cov + np.diag(ridge), ridge


def fit_style_filter(
    features: np.ndarray, style: str, seed: int = 0, support_fraction: float | None = None
) -> StyleFilter:
    """Fit the Gaussian of one style from its raw feature vectors ``features`` (n, 6).

    Uses ``MinCovDet(random_state=seed)`` (``support_fraction`` passed through, default
    sklearn's), with the fallbacks described in the module docstring. Deterministic.
    """
    x = np.asarray(features, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] != N_FEATURES:
        x = x.reshape(-1, N_FEATURES) if x.size == 0 else x
        if x.ndim != 2 or x.shape[1] != N_FEATURES:
            raise ValueError(f"features must be (n, {N_FEATURES}), got {x.shape}")
    finite = np.all(np.isfinite(x), axis=1)
    n_ignored = int((~finite).sum())
    x = x[finite]
    n = len(x)
    if n == 0:
        return StyleFilter(
            style=style,
            mean=np.zeros(N_FEATURES),
            cov=np.eye(N_FEATURES),
            n_fit=0,
            support_fraction=0.0,
            method="empty",
            n_ignored=n_ignored,
        )
    var = x.var(axis=0)
    scale = np.where(var > 0, var, 0.0) + RIDGE_ABS * (1.0 + x.mean(axis=0) ** 2)
    active = np.ptp(x, axis=0) > 0
    n_active = int(active.sum())
    mean = x.mean(axis=0)
    cov = np.zeros((N_FEATURES, N_FEATURES))
    if n_active == 0:
        support, method = 1.0, "empirical (all features constant)"
    elif n <= N_FEATURES or n <= n_active:
        m, c = _empirical(x[:, active])
        mean[active] = m
        cov[np.ix_(active, active)] = c
        support, method = 1.0, f"empirical (n={n} too few samples for MCD)"
    else:
        m, c, support, method = _mcd(x[:, active], int(seed), support_fraction)
        mean[active] = m
        cov[np.ix_(active, active)] = c
    cov, ridge = _regularise(cov, scale)
    if np.any(ridge > 0):
        method += "+ridge"
    return StyleFilter(
        style=style,
        mean=mean,
        cov=cov,
        n_fit=n,
        support_fraction=float(support),
        method=method,
        ridge=ridge,
        n_ignored=n_ignored,
    )


def fit_filters(features_by_style: dict[str, np.ndarray], seed: int = 0) -> dict[str, StyleFilter]:
    """``fit_style_filter`` for each style (canonical ``STYLES`` order, then others sorted)."""
    return {s: fit_style_filter(features_by_style[s], s, seed) for s in _ordered(features_by_style)}


def _ordered(styles: Any) -> list[str]:
    styles = list(styles)
    return [s for s in STYLES if s in styles] + sorted(s for s in styles if s not in STYLES)


# --------------------------------------------------------------------------- scoring
def mahalanobis_sq(features: np.ndarray, filt: StyleFilter) -> np.ndarray:
    """Squared Mahalanobis distance of each row of ``features`` (n, 6) under ``filt``.

    Rows with non-finite values get ``inf``.
    """
    x = np.atleast_2d(np.asarray(features, dtype=np.float64))
    if x.shape[-1] != N_FEATURES:
        raise ValueError(f"features must be (n, {N_FEATURES}), got {x.shape}")
    out = np.full(len(x), np.inf)
    finite = np.all(np.isfinite(x), axis=1)
    if finite.any():
        chol = np.linalg.cholesky(filt.cov)
        diff = (x[finite] - filt.mean).T
        z = np.linalg.solve(chol, diff)
        out[finite] = np.einsum("ij,ij->j", z, z)
    return out


def conformance_score(features: np.ndarray, filt: StyleFilter) -> np.ndarray:
    """``S = 100 · (1 − χ²_cdf(D², 6))`` in [0, 100] for each row (non-finite rows: 0)."""
    d2 = mahalanobis_sq(features, filt)
    return np.clip(100.0 * chi2.sf(d2, N_FEATURES), 0.0, 100.0)


# --------------------------------------------------------------------------- filter.json
def save_filters(
    path: str | os.PathLike[str], filters: dict[str, StyleFilter], threshold: float
) -> Path:
    """Write ``filter.json`` (per style μ, Σ, n, method, ...; plus the threshold) atomically."""
    obj = {
        "version": FILTER_FORMAT_VERSION,
        "threshold": float(threshold),
        "feature_names": list(FEATURE_NAMES),
        "styles": {s: filters[s].to_json() for s in _ordered(filters)},
    }
    return atomic_write_json(path, obj)


def load_filters(path: str | os.PathLike[str]) -> tuple[dict[str, StyleFilter], float]:
    """Read ``filter.json``: ``(filters by style, threshold)``."""
    obj = json.loads(Path(path).read_text(encoding="utf-8"))
    names = obj.get("feature_names", list(FEATURE_NAMES))
    if list(names) != list(FEATURE_NAMES):
        raise ValueError(f"{path}: feature names {names} differ from {list(FEATURE_NAMES)}")
    filters = {s: StyleFilter.from_json(s, v) for s, v in obj.get("styles", {}).items()}
    return filters, float(obj.get("threshold", CONFORMANCE_THRESHOLD))


# --------------------------------------------------------------------------- dataset level
def _features_matrix(column: pa.ChunkedArray | pa.Array) -> np.ndarray:
    """(n, 6) float matrix from a ``features`` list column; null/short rows become NaN."""
    rows = column.to_pylist()
    out = np.full((len(rows), N_FEATURES), np.nan)
    for i, r in enumerate(rows):
        if r is not None and len(r) == N_FEATURES:
            out[i] = [np.nan if v is None else v for v in r]
    return out


def _score_table(table: pa.Table, filters: dict[str, StyleFilter]) -> np.ndarray:
    """Conformance of each row of a table with ``style`` and ``features`` under its style."""
    styles = np.asarray(table["style"].to_pylist(), dtype=object)
    feats = _features_matrix(table["features"])
    scores = np.zeros(len(styles))
    for s in _ordered({x for x in styles if x is not None}):
        if s in filters:
            mask = styles == s
            scores[mask] = conformance_score(feats[mask], filters[s])
    return scores


def _rewrite_shards(
    store: DatasetStore, filters: dict[str, StyleFilter], threshold: float
) -> dict[str, dict[str, Any]]:
    """Fill ``conformance``/``kept`` in every shard (only files whose bytes change are
    replaced) and return the per-style summary."""
    counts: dict[str, list[int]] = {}
    for path in store.iter_shards():
        table = store.read_shard(path)
        scores = _score_table(table, filters)
        kept = scores > threshold
        idx = table.schema.get_field_index
        table = table.set_column(
            idx("conformance"), "conformance", pa.array(scores, type=pa.float64())
        )
        table = table.set_column(idx("kept"), "kept", pa.array(kept, type=pa.bool_()))
        data = table_to_parquet_bytes(table)
        if path.read_bytes() != data:
            atomic_write_bytes(path, data)
        for s, k in zip(table["style"].to_pylist(), kept, strict=True):
            c = counts.setdefault(str(s), [0, 0])
            c[0] += 1
            c[1] += int(k)
    return {
        s: {"n": n, "kept": k, "kept_pct": 100.0 * k / n if n else 0.0}
        for s in _ordered(counts)
        for n, k in [counts[s]]
    }


def apply_filter(
    data_dir: str | os.PathLike[str], threshold: float = CONFORMANCE_THRESHOLD, seed: int = 0
) -> dict[str, dict[str, Any]]:
    """Fit the per-style filters on all shards, write ``filter.json`` and fill every shard.

    Reads ``style`` and ``features`` of all shards (sorted order), fits one ``StyleFilter`` per
    style, saves them with ``threshold``, then rewrites each shard with ``conformance`` and
    ``kept = conformance > threshold`` (other columns unchanged). Returns
    ``{style: {n, kept, kept_pct}}``. Running it again on unchanged data changes no byte.

    The fits use the clean rollouts' instances only; recovery instances (``planner.recovery``)
    are scored and kept under the same fits and threshold. Their labels are the planner's way
    back from perturbed states (speed errors made up, offsets corrected), not how a style drives
    from its own states; fitted on, they would widen each style's Gaussian and change which
    clean instances are kept, so a dataset with recovery rollouts would not keep the same clean
    set as the one without (and exports of the two would not compare).
    """
    store = DatasetStore(data_dir)
    table = store.read_instances(columns=["style", "features", "recovery"])
    clean = ~np.asarray(table["recovery"].to_pylist(), dtype=bool)
    table = table.filter(pa.array(clean))
    styles = np.asarray(table["style"].to_pylist(), dtype=object)
    feats = _features_matrix(table["features"])
    by_style = {s: feats[styles == s] for s in {x for x in styles if x is not None}}
    filters = fit_filters(by_style, seed=seed)
    save_filters(store.filter_path, filters, threshold)
    return _rewrite_shards(store, filters, threshold)


def refilter(
    data_dir: str | os.PathLike[str], threshold: float | None = None
) -> dict[str, dict[str, Any]]:
    """Re-score all shards with the saved ``filter.json`` (no refit) at a new ``threshold``.

    ``threshold=None`` keeps the saved one (useful after adding shards). The new threshold is
    written back to ``filter.json``. Returns the same summary as ``apply_filter``.
    """
    store = DatasetStore(data_dir)
    if not store.filter_path.exists():
        raise FileNotFoundError(f"{store.filter_path} not found: run apply_filter first")
    filters, saved = load_filters(store.filter_path)
    threshold = saved if threshold is None else float(threshold)
    if threshold != saved:
        save_filters(store.filter_path, filters, threshold)
    return _rewrite_shards(store, filters, threshold)
