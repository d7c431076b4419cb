"""Block averages and Student-t confidence intervals (thesis Sec. 3.3.3: blocks of Delta t* = 10 from t* = 40).

A time series x(t) is cut into consecutive blocks [start + k B, start + (k+1) B); only complete blocks are kept
(the data must reach the block's end). The estimate is the mean of the block means and the 95% confidence interval is
t_{0.975, n-1} s / sqrt(n) over n block means (Student t, because n is small: with 6 blocks the normal quantile
1.96 would cover only ~89%). Several runs (seeds) are combined either by pooling all their blocks (the thesis's
"block averaging the results for three runs") or by a t interval over the per-run means ("over seeds"); both are
returned by ``summarise``.

The thesis takes its block means as independent. They are not where a block is shorter than the series'
correlation time: chapter 4's blocks, the thesis's 10 time units scaled by ``time_scale``, are 0.04-0.2 strain
units, and their lag-1 autocorrelation was 0.7-0.94, which made the naive interval 5-15x narrower than the spread
between seeds. The pooled interval therefore merges adjacent blocks (Flyvbjerg & Petersen's blocking) while their
lag-1 autocorrelation is larger than that of independent blocks, and widens the interval of what remains by the
AR(1) effective sample size (``decorrelated_interval``).
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import xarray as xr

DEFAULT_BLOCK = 10.0
DEFAULT_START = 40.0
DEFAULT_LEVEL = 0.95


def ci_name(level: float = DEFAULT_LEVEL) -> str:
    """Suffix of a confidence-interval variable: 'ci95' for level 0.95."""
    return f"ci{round(100 * level):d}"


def mean_sem(samples, axis: int = 0):
    """Mean, standard error of the mean and finite-sample count along ``axis`` (NaNs ignored)."""
    x = np.moveaxis(np.asarray(samples, dtype=float), axis, 0)
    n = np.sum(np.isfinite(x), axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        total = np.nansum(x, axis=0)
        mean = np.where(n > 0, total / np.maximum(n, 1), np.nan)
        dev = np.where(np.isfinite(x), x - mean, 0.0)
        var = np.sum(dev * dev, axis=0) / np.maximum(n - 1, 1)
        sem = np.where(n >= 2, np.sqrt(var / np.maximum(n, 1)), np.nan)
    return mean, sem, n


def _beta_continued_fraction(x: float, a: float, b: float) -> float:
    """The continued fraction of the incomplete beta function at x < (a + 1)/(a + b + 2), by the modified Lentz
    method (the classical even/odd form; it converges in O(sqrt(max(a, b))) terms there)."""
    tiny = 1e-300
    c, d = 1.0, 1.0 - (a + b) * x / (a + 1.0)
    d = 1.0 / (d if abs(d) > tiny else tiny)
    fraction = d
    for m in range(1, 10_000):
        for numerator in (m * (b - m) * x / ((a + 2 * m - 1) * (a + 2 * m)),
                          -(a + m) * (a + b + m) * x / ((a + 2 * m) * (a + 2 * m + 1))):
            d = 1.0 + numerator * d
            d = 1.0 / (d if abs(d) > tiny else tiny)
            c = 1.0 + numerator / c
            c = c if abs(c) > tiny else tiny
            fraction *= c * d
        if abs(c * d - 1.0) < 1e-16:
            return fraction
    raise ArithmeticError(f"incomplete beta continued fraction did not converge at x = {x}, a = {a}, b = {b}")


def regularized_incomplete_beta(x: float, a: float, b: float) -> float:
    """I_x(a, b) = B(x; a, b) / B(a, b) for 0 <= x <= 1 and a, b > 0 (to ~1e-13 relative for a, b <= 500; the
    log B(a, b) from lgamma differences loses digits beyond)."""
    if x <= 0.0:
        return 0.0
    if x >= 1.0:
        return 1.0
    log_front = (math.lgamma(a + b) - math.lgamma(a) - math.lgamma(b) + a * math.log(x) + b * math.log1p(-x))
    if x < (a + 1.0) / (a + b + 2.0):
        return math.exp(log_front) * _beta_continued_fraction(x, a, b) / a
    return 1.0 - math.exp(log_front) * _beta_continued_fraction(1.0 - x, b, a) / b  # I_x(a, b) = 1 - I_(1-x)(b, a)


def _t_probability_beyond(t: float, dof: float, central: bool) -> float:
    """P(|T| < t) (``central``) or P(|T| > t) for Student's t, t >= 0, each by the incomplete beta form that has
    no cancellation there: I_(t^2/(dof + t^2))(1/2, dof/2) and I_(dof/(dof + t^2))(dof/2, 1/2)."""
    if central:
        return regularized_incomplete_beta(t * t / (dof + t * t), 0.5, 0.5 * dof)
    return regularized_incomplete_beta(dof / (dof + t * t), 0.5 * dof, 0.5)


def t_density(t: float, dof: float) -> float:
    """The Student-t probability density at t."""
    log_norm = math.lgamma(0.5 * (dof + 1.0)) - math.lgamma(0.5 * dof) - 0.5 * math.log(dof * math.pi)
    return math.exp(log_norm - 0.5 * (dof + 1.0) * math.log1p(t * t / dof))


def _t_quantile_scalar(probability: float, dof: float) -> float:
    if not 0.0 < probability < 1.0 or not dof > 0.0:
        return math.nan
    if probability == 0.5:
        return 0.0
    # solve P(|T| < t) = |2p - 1| near the centre, P(|T| > t) = 2 min(p, 1 - p) in the tails
    central = abs(2.0 * probability - 1.0) < 0.5
    target = abs(2.0 * probability - 1.0) if central else 2.0 * min(probability, 1.0 - probability)
    sign = 1.0 if central else -1.0  # the sign of d(probability)/dt = +-2 density

    def excess(t: float) -> float:  # > 0: t below the root; Newton's step is then excess / (2 density)
        return sign * (target - _t_probability_beyond(t, dof, central))

    low, high = 0.0, 1.0
    while excess(high) > 0.0:
        low, high = high, 2.0 * high
    t = 0.5 * (low + high)
    for _ in range(200):  # Newton, kept inside the bracket (bisection where it would leave it)
        e = excess(t)
        if e == 0.0:
            break
        if e > 0.0:
            low = t
        else:
            high = t
        density = t_density(t, dof)
        newton = t + e / (2.0 * density) if density > 0.0 else math.inf  # far in a tail: bisect
        t_next = newton if low < newton < high else 0.5 * (low + high)
        if abs(t_next - t) <= 4e-16 * t_next:
            t = t_next
            break
        t = t_next
    return t if probability > 0.5 else -t


def t_quantile(probability: float, dof):
    """The Student-t quantile t_{probability, dof} (scipy.stats.t.ppf; ``dof`` a number or an array).

    Written here rather than imported: scipy.special alone costs ~0.5 s of CPU in every analysis and figure
    process (about 90 s of the default workflow's 176 such jobs). P(T > t) is the regularised incomplete beta
    function (Abramowitz & Stegun 26.7.1, 26.5.8 for its continued fraction), inverted by safeguarded Newton;
    tests/test_analysis_statistics.py holds it against scipy to 1e-12.
    """
    dof = np.asarray(dof, dtype=float)
    values = {d: _t_quantile_scalar(float(probability), d) for d in np.unique(dof).tolist()}
    out = np.vectorize(values.__getitem__, otypes=[float])(dof) if dof.size else dof.copy()
    return out if out.ndim else float(out)


def t_interval(samples, level: float = DEFAULT_LEVEL, axis: int = 0):
    """Mean, half-width t_{(1+level)/2, n-1} s/sqrt(n) of the Student-t interval, and the count (NaNs ignored).

    The half-width is NaN with fewer than two samples.
    """
    mean, sem, n = mean_sem(samples, axis)
    q = t_quantile(0.5 + level / 2.0, np.maximum(n - 1, 1))
    return mean, q * sem, n


def lag1_autocorrelation(blocks):
    """Lag-1 autocorrelation of block means about their grand mean, pooled over runs: ``blocks`` (run, block, ...),
    the pairs (k, k+1) within each run (NaNs and the pairs they touch ignored). A grand mean, not each run's, so
    that runs sitting apart (a between-seed spread that pooled blocks would hide) count as correlation."""
    x = np.asarray(blocks, dtype=float)
    with np.errstate(invalid="ignore", divide="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN elements: NaN, said by the caller's counts
        dev = x - np.nanmean(x, axis=(0, 1))
        lagged = dev[:, :-1] * dev[:, 1:]
        variance = np.nansum(dev * dev, axis=(0, 1)) / np.maximum(np.sum(np.isfinite(dev), axis=(0, 1)), 1)
        covariance = np.nansum(lagged, axis=(0, 1)) / np.maximum(np.sum(np.isfinite(lagged), axis=(0, 1)), 1)
        return np.where(variance > 0, covariance / variance, np.nan)


def debiased_lag1(r1, n):
    """The AR(1) coefficient whose sample lag-1 autocorrelation over n values has mean r1: E[r1] = rho - (1 + 3 rho)/n
    to first order in 1/n (Marriott & Pope 1954), so rho = (n r1 + 1)/(n - 3); NaN with n <= 3."""
    n = np.asarray(n, dtype=float)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 3, (n * r1 + 1.0) / (n - 3.0), np.nan)


def decorrelated_interval(blocks, level: float = DEFAULT_LEVEL, min_blocks: int = 4):
    """Mean and Student-t half-width of block means ``blocks`` (run, block, ...) pooled over runs, with blocks that
    are correlated in time made independent first.

    Adjacent blocks of each run are averaged in pairs (the blocking transformation of Flyvbjerg & Petersen 1989)
    while the debiased lag-1 autocorrelation of the pooled blocks exceeds one standard error of independent ones,
    1/sqrt(n), and at least ``min_blocks`` merged blocks would remain, element by element. The level where it stops
    gives the standard error of an AR(1) series with the sample lag-1 autocorrelation r1 there, s/sqrt(n_eff) with
    n_eff = n (1 - r1)/(1 + r1) and r1 clipped to [0, 0.9], times the Student-t quantile of the n blocks there,
    t_{(1+level)/2, n-1}. (The debiased r1 there, or the quantile at n_eff - 1, overshoot with the few blocks left:
    95th-percentile widths 4-9x the ideal one.) On independent blocks it covers 96 % (6-48 blocks); on 48 AR(1)
    block means it covers 93 / 88 / 81 % at rho = 0.5 / 0.8 / 0.9, where the plain interval covers 75 / 46 / 32 %,
    with median widths 0.7-1.1x and 95th percentiles under 2.2x the ideal one (tests/test_analysis_statistics.py).
    Returns (mean, half-width, blocks merged into one, r1 at the level used, n_eff there); the mean is that of all
    blocks.
    """
    x = np.asarray(blocks, dtype=float)
    mean, _, _ = mean_sem(x.reshape((-1,) + x.shape[2:]))
    rest = x.shape[2:]
    half, merged_into_one, r1_used, n_used = np.full(rest, np.nan), np.ones(rest), np.full(rest, np.nan), np.zeros(rest)
    pending = np.ones(rest, dtype=bool)
    level_blocks, merged = x, 1
    while np.any(pending):
        _, sem, n = mean_sem(level_blocks.reshape((-1,) + rest))
        r1 = lag1_autocorrelation(level_blocks)
        rho = debiased_lag1(r1, n)
        correlated = np.isfinite(rho) & (rho > 1.0 / np.sqrt(np.maximum(n, 1)))
        settle = pending & ~(correlated & np.bool_(level_blocks.shape[1] // 2 >= min_blocks))
        if np.any(settle):
            r = np.where(np.isfinite(r1), np.clip(r1, 0.0, 0.9), 0.0)  # the sample value: debiased, it overshoots
            n_eff = n * (1.0 - r) / (1.0 + r)
            with np.errstate(invalid="ignore", divide="ignore"):
                width = t_quantile(0.5 + level / 2.0, np.maximum(n - 1, 1)) * sem * np.sqrt(n / n_eff)
            half = np.where(settle, width, half)
            merged_into_one = np.where(settle, merged, merged_into_one)
            r1_used = np.where(settle, r1, r1_used)
            n_used = np.where(settle, n_eff, n_used)
            pending &= ~settle
        pairs = level_blocks.shape[1] // 2
        level_blocks = 0.5 * (level_blocks[:, 0 : 2 * pairs : 2] + level_blocks[:, 1 : 2 * pairs : 2])
        merged *= 2
    return mean, half, merged_into_one, r1_used, n_used


def block_edges(time, block: float = DEFAULT_BLOCK, start: float = DEFAULT_START, end: float | None = None) -> np.ndarray:
    """Edges of the complete blocks covered by the sample times ``time`` (one more edge than blocks).

    A block counts as complete when the samples reach its end to within one sample spacing (samples at
    t = 40, 40.1, ..., 99.9 fill the block [90, 100)). ``end`` (None: the last sample) closes the window: blocks
    end at or before it (Ch. 4 averages over t4 < t <= t5 of a longer run).
    """
    t = np.asarray(time, dtype=float)
    t = t[np.isfinite(t)]
    if end is not None:
        t = t[t <= end * (1 + 1e-12)]
    if block <= 0:
        raise ValueError(f"block length must be positive, got {block}")
    if t.size == 0 or t.max() < start:
        return np.array([float(start)])
    spacing = float(np.median(np.diff(np.unique(t)))) if np.unique(t).size > 1 else 0.0
    n = int(np.floor((t.max() - start + spacing) / block + 1e-9))
    if end is not None:
        n = min(n, int(np.floor((end - start) / block + 1e-9)))
    return start + block * np.arange(max(n, 0) + 1)


def block_means(values, time, block: float = DEFAULT_BLOCK, start: float = DEFAULT_START, end: float | None = None):
    """Means of ``values`` (time first, any trailing shape) over the complete blocks; returns (means, block starts)."""
    v = np.asarray(values, dtype=float)
    t = np.asarray(time, dtype=float)
    edges = block_edges(t, block, start, end)
    n_blocks = edges.size - 1
    out = np.full((n_blocks,) + v.shape[1:], np.nan)
    idx = np.searchsorted(edges, t, side="right") - 1
    for k in range(n_blocks):
        sel = idx == k
        if np.any(sel):
            out[k] = mean_sem(v[sel])[0]
    return out, edges[:-1]


def block_average(values, time, block: float = DEFAULT_BLOCK, start: float = DEFAULT_START,
                  level: float = DEFAULT_LEVEL) -> xr.Dataset:  # fmt: skip
    """Block average of one series (time first): block means, their mean, standard error and t interval."""
    means, starts = block_means(values, time, block, start)
    mean, sem, n = mean_sem(means)
    q = t_quantile(0.5 + level / 2.0, np.maximum(n - 1, 1))
    extra = [f"dim_{k}" for k in range(means.ndim - 1)]
    return xr.Dataset(
        {
            "block_mean": (("block", *extra), means),
            "block_start": ("block", starts),
            "mean": (extra, mean),
            "sem": (extra, sem),
            ci_name(level): (extra, q * sem),
            "n_blocks": (extra, n),
        },
        attrs={"block": block, "start": start, "level": level,
               "method": "mean over complete blocks; Student-t interval over the block means"},
    )  # fmt: skip


def summarise(ds: xr.Dataset, variables, *, dim: str = "frame", time: str = "time", block: float = DEFAULT_BLOCK,
              start: float = DEFAULT_START, level: float = DEFAULT_LEVEL, end: float | None = None) -> xr.Dataset:  # fmt: skip
    """Block statistics of ``variables`` (each with dimension ``dim``; optionally a leading ``run`` dimension).

    For each variable v it returns ``v_block`` (run, block, ...) (and once ``block_start`` (run, block)), the pooled
    estimate ``v_mean`` and ``v_ci95`` over all blocks of all runs, and, with two or more runs, ``v_seed_mean``
    and ``v_seed_ci95`` (t interval over the per-run block means). Variables or runs without a complete block
    after ``start`` (and before ``end``, None: the end of the run) give NaN. Units are copied from the variable.
    """
    if "run" not in ds.dims:
        ds = ds.expand_dims("run")
    n_run = ds.sizes["run"]
    out = {}
    for name in variables:
        var = ds[name].transpose("run", dim, ...)
        rest_dims = var.dims[2:]
        per_run, starts = [], []
        for r in range(n_run):
            t = ds[time].isel(run=r).values if "run" in ds[time].dims else ds[time].values
            m, s = block_means(var.isel(run=r).values, t, block, start, end)
            per_run.append(m)
            starts.append(s)
        n_blk = max((m.shape[0] for m in per_run), default=0)
        shape_rest = var.shape[2:]
        blocks = np.full((n_run, n_blk) + shape_rest, np.nan)
        bstart = np.full((n_run, n_blk), np.nan)
        for r, (m, s) in enumerate(zip(per_run, starts)):
            blocks[r, : m.shape[0]] = m
            bstart[r, : s.shape[0]] = s
        mean, half, merged, r1, _ = decorrelated_interval(blocks, level)
        attrs = {k: v for k, v in var.attrs.items() if k in ("units", "long_name", "equation")}
        out[f"{name}_block"] = xr.DataArray(blocks, dims=("run", "block", *rest_dims), attrs=attrs)
        out["block_start"] = xr.DataArray(
            bstart, dims=("run", "block"), attrs={"units": "t_s", "long_name": "block start time"}
        )
        out[f"{name}_mean"] = xr.DataArray(
            mean, dims=rest_dims, attrs={**attrs, "estimate": "mean over all blocks of all runs"}
        )
        out[f"{name}_{ci_name(level)}"] = xr.DataArray(
            half,
            dims=rest_dims,
            attrs={**attrs, "estimate": f"{level:.0%} Student-t half-width over the pooled blocks, decorrelated"
                                        " (statistics.decorrelated_interval)"},
        )
        out[f"{name}_blocks_merged"] = xr.DataArray(
            merged, dims=rest_dims, attrs={"long_name": "blocks averaged into one before the pooled interval"}
        )
        out[f"{name}_block_r1"] = xr.DataArray(
            r1, dims=rest_dims, attrs={"long_name": "lag-1 autocorrelation of the blocks the interval used"}
        )
        if n_run >= 2:
            run_means = np.stack([mean_sem(blocks[r])[0] for r in range(n_run)])
            smean, shalf, _ = t_interval(run_means, level)
            out[f"{name}_seed_mean"] = xr.DataArray(
                smean, dims=rest_dims, attrs={**attrs, "estimate": "mean of the per-run block averages"}
            )
            out[f"{name}_seed_{ci_name(level)}"] = xr.DataArray(
                shalf,
                dims=rest_dims,
                attrs={**attrs, "estimate": f"{level:.0%} Student-t half-width over runs (seeds)"},
            )
    return xr.Dataset(out, attrs={"block": block, "start": start, "end": "end of run" if end is None else end,
                                  "level": level})


def over_runs(values, level: float = DEFAULT_LEVEL):
    """Mean and t half-width over independent runs (first axis) of per-run estimates."""
    mean, half, _ = t_interval(values, level)
    return mean, half
