"""Per-sample trajectory metrics of the paper (Sec. III-A) and their aggregation.

Design: everything is vectorised numpy over arrays of states ``(..., T, 5)`` as
``[x, y, v, a, heading]`` (any leading batch shape), with a boolean validity mask ``(...)`` that
says which samples the model generated (parsed) at all. Per-sample outputs are ``NaN`` where a
sample is invalid — never a magic number — so that ``aggregate`` can state both of the paper's
conventions explicitly: means over generated samples, and the all-samples form in which a failed
generation counts as PSR 0 / MR 1. KCE uses the project's single kinematic extrapolation,
``stylevla.kinematics.consistency_errors``, starting from the current ego state.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from stylevla.kinematics import FUTURE_DT, consistency_errors, wrap_angle

#: Keys of ``per_sample_metrics``' result, in report order.
METRIC_KEYS: tuple[str, ...] = ("ade", "fde", "psr", "mr", "kce", "mae_v", "mae_heading")
#: PSR threshold: a sample "succeeds" when its ADE is below this (m).
PSR_ADE_M = 1.0
#: MR threshold: a sample "misses" when its FDE is above this (m).
MR_FDE_M = 2.0
#: Metrics only defined on generated samples (their all-samples mean does not exist).
GENERATED_ONLY: tuple[str, ...] = ("ade", "fde", "kce", "mae_v", "mae_heading")
#: Samples per block of the vectorised computation (cache-sized).
_BLOCK = 4096


def _check_states(name: str, arr: np.ndarray) -> np.ndarray:
    arr = np.asarray(arr, dtype=np.float64)
    if arr.ndim < 2 or arr.shape[-1] != 5 or arr.shape[-2] < 1:
        raise ValueError(f"{name} must have shape (..., T, 5) with T >= 1, got {arr.shape}")
    return arr


def per_sample_metrics(
    pred: np.ndarray,
    gt: np.ndarray,
    valid: np.ndarray,
    current: np.ndarray,
    dt: float = FUTURE_DT,
) -> dict[str, np.ndarray]:
    """ADE, FDE, PSR, MR, KCE, MAE_v and MAE_heading of every sample, shape ``pred.shape[:-2]``.

    - ``pred``, ``gt``: (..., T, 5) ``[x, y, v, a, heading]`` in the ego frame; ``pred`` may hold
      anything (e.g. NaN) where ``valid`` is false.
    - ``valid``: (...) bool, whether the model generated (parsed) an answer for the sample.
    - ``current``: the current ego state ŝ_0, (..., 5) or anything broadcasting to it (in the ego
      frame ``[0, 0, v0, a0, 0]``); KCE checks the first predicted position against it too.

    ADE/FDE: mean/final Euclidean distance on (x, y). PSR = [ADE < 1 m], MR = [FDE > 2 m] as
    float 0/1. KCE: mean over the T steps of ‖p̂_{t+1} − f(ŝ_t)‖, f the paper's kinematic
    extrapolation with Δt = ``dt``. MAE_v: mean |v̂ − v|; MAE_heading: mean |wrap(θ̂ − θ)| with the
    difference wrapped to (−π, π]. Invalid samples are NaN in every output.
    """
    pred = _check_states("pred", pred)
    gt = _check_states("gt", gt)
    if pred.shape != gt.shape:
        raise ValueError(f"pred {pred.shape} and gt {gt.shape} differ in shape")
    batch = pred.shape[:-2]
    valid = np.broadcast_to(np.asarray(valid, dtype=bool), batch)
    current = np.broadcast_to(np.asarray(current, dtype=np.float64), (*batch, 5))

    flat_pred = pred.reshape(-1, *pred.shape[-2:])
    flat_gt = gt.reshape(flat_pred.shape)
    flat_cur = current.reshape(-1, 5)
    n = flat_pred.shape[0]
    out = {key: np.empty(n, dtype=np.float64) for key in METRIC_KEYS}
    # Blocks of a few thousand samples keep the temporaries in cache: ~3x faster than one pass
    # over a million samples, and no huge intermediate allocations.
    with np.errstate(invalid="ignore", over="ignore"):
        for start in range(0, n, _BLOCK):
            stop = min(start + _BLOCK, n)
            _block_metrics(
                flat_pred[start:stop], flat_gt[start:stop], flat_cur[start:stop], dt, out, start
            )
    invalid = ~valid.reshape(-1)
    for arr in out.values():
        arr[invalid] = np.nan
    return {key: arr.reshape(batch) for key, arr in out.items()}


def _block_metrics(
    pred: np.ndarray,
    gt: np.ndarray,
    current: np.ndarray,
    dt: float,
    out: dict[str, np.ndarray],
    start: int,
) -> None:
    """Metrics of (b, T, 5) samples written into ``out[key][start:start + b]``."""
    sl = slice(start, start + pred.shape[0])
    dx = pred[..., 0] - gt[..., 0]
    dy = pred[..., 1] - gt[..., 1]
    dist = np.sqrt(dx * dx + dy * dy)
    ade = dist.mean(axis=-1)
    fde = dist[..., -1]
    out["ade"][sl] = ade
    out["fde"][sl] = fde
    psr = (ade < PSR_ADE_M).astype(np.float64)
    mr = (fde > MR_FDE_M).astype(np.float64)
    # a NaN distance must not read as "no success" / "no miss"
    psr[np.isnan(ade)] = np.nan
    mr[np.isnan(fde)] = np.nan
    out["psr"][sl] = psr
    out["mr"][sl] = mr
    out["kce"][sl] = consistency_errors(pred, initial=current, dt=dt).mean(axis=-1)
    out["mae_v"][sl] = np.abs(pred[..., 2] - gt[..., 2]).mean(axis=-1)
    out["mae_heading"][sl] = np.abs(wrap_angle(pred[..., 4] - gt[..., 4])).mean(axis=-1)


def _masked_mean(values: np.ndarray, mask: np.ndarray) -> float:
    """Mean of ``values`` over ``mask`` ignoring NaN; NaN if nothing is left (no warning)."""
    sel = values[mask]
    sel = sel[~np.isnan(sel)]
    return float(sel.mean()) if sel.size else float("nan")


def aggregate(
    per_sample: Mapping[str, np.ndarray],
    valid: np.ndarray,
    seconds: np.ndarray | None = None,
) -> dict[str, float]:
    """Dataset-level numbers from ``per_sample_metrics``' output (rates as fractions in [0, 1]).

    - ``<metric>`` for every per-sample key (ADE, FDE, PSR, MR, KCE, MAE_v, MAE_heading): the
      mean over *generated* samples — the paper's "metrics are computed on generated
      trajectories". NaN when nothing was generated.
    - ``psr_all``, ``mr_all``: over *all* samples, a failed generation counting as PSR 0 and
      MR 1 (how the tables report models that generate nothing: PSR 0 %, MR 100 %). ADE, FDE,
      KCE and the MAEs have no all-samples form: a missing trajectory has no distance.
    - ``n_samples``, ``n_generated``, ``generation_rate`` (n_generated / n_samples).
    - ``mean_time_s``: mean of ``seconds`` (per-sample inference time, failures included, since
      the time was spent) or NaN without it.
    """
    valid = np.asarray(valid, dtype=bool).reshape(-1)
    n = valid.size
    n_gen = int(valid.sum())
    out: dict[str, float] = {}
    for key, values in per_sample.items():
        values = np.asarray(values, dtype=np.float64).reshape(-1)
        if values.size != n:
            raise ValueError(f"per_sample[{key!r}] has {values.size} samples, valid has {n}")
        out[key] = _masked_mean(values, valid)
    everything = np.ones(n, dtype=bool)
    if "psr" in per_sample:
        psr = np.where(valid, np.asarray(per_sample["psr"], dtype=np.float64).reshape(-1), 0.0)
        out["psr_all"] = _masked_mean(psr, everything)
    if "mr" in per_sample:
        mr = np.where(valid, np.asarray(per_sample["mr"], dtype=np.float64).reshape(-1), 1.0)
        out["mr_all"] = _masked_mean(mr, everything)
    out["n_samples"] = float(n)
    out["n_generated"] = float(n_gen)
    out["generation_rate"] = n_gen / n if n else float("nan")
    if seconds is None:
        out["mean_time_s"] = float("nan")
    else:
        secs = np.asarray(seconds, dtype=np.float64).reshape(-1)
        if secs.size != n:
            raise ValueError(f"seconds has {secs.size} samples, valid has {n}")
        out["mean_time_s"] = _masked_mean(secs, everything)
    return out
