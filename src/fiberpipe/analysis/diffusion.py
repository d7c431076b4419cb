"""Translational and rotational diffusivities from frames (thesis Eqs. 2.133-2.135, 3.19-3.21, Fig. 3.2).

* Mean-square displacement over many time origins t' of the unwrapped centres,
  MSD(t) = <|r(t' + t) - r(t')|^2> = 2 d D_T t (d = 3 for ``directions='xyz'``: Eq. 3.19's 6 D_T t). D_T is the
  least-squares slope (with intercept) over the window fit_start <= t <= fit_end divided by 2d. Under shear use
  ``directions='y'`` (vorticity), which the flow does not convect.
* Aftereffect operator (Eq. 3.20) <R(t)> = <p(t') p(t')>^(-1) . <p(t') p(t' + t)>, both averages over fibers
  and the same origins; Tr <R> = 3 exp(-2 D_R t) (Eq. 3.21). D_R is the slope through the origin of
  -ln(Tr R / 3) / 2 up to the first lag with Tr R <= trace_threshold (0.3 in Sec. 3.3.1).
* Body-frame estimates (an addition): increments of the centre between frames are rotated into the fiber frame
  with the mid-step quaternion and summed, C(t) = sum R(q_mid) (r_(k+1) - r_k); then <dC_par^2> = 2 D_par t and
  <|dC_perp|^2> = 4 D_perp t. This needs D_R dt_frame << 1 (orientation nearly constant between frames).
* Short-time (isolated fiber) values from the resistance functions, in b^2/t_s:
  D_par0 = (4/3) r_p^2 (Y^C/X^A) D_R*, D_perp0 = (4/3) r_p^2 (Y^C/Y^A) D_R*, D_T0 = (D_par0 + 2 D_perp0)/3 and
  D_R0 = D_R* (= D_R t_s: 1 for t_s = 1/D_R, 1/Pe for t_s = 1/shear rate), from
  D_par = k_B T/(6 pi eta0 l X^A) and D_R = k_B T/(8 pi eta0 l^3 Y^C). The normalised D_T* = D_T/D_T0 and
  D_R* = D_R/D_R0 are those of Fig. 3.2 (the thesis fitted its short-time values from t* <= 1e-4 instead).

Errors: fibers are split into ``groups`` interleaved groups (fiber index mod groups); each group gives its own
estimate and the standard error is their standard deviation / sqrt(groups).
"""

from __future__ import annotations

import numpy as np
import xarray as xr

from ..physics.langevin import ballistic_time, relaxation_times
from ..physics.quaternion import rotation_matrix
from ..physics.resistance import short_time_diffusivities  # noqa: F401 (part of the analysis API)
from . import statistics
from .base import (
    CHUNK, ROTATIONAL_DIFFUSIVITY, Analysis, AnalysisError, Parameter, count, effective_rotational_diffusivity, positive,
)

_AXES = {"x": 0, "y": 1, "z": 2}


class DiffusionAccumulator:
    """Streams frames (in order, any chunking) and accumulates MSDs and <pp> correlations for lags 0..max_lag.

    Memory: the active origins' positions, axes and body displacements, (max_lag/origin_every + 1) x N x 9 floats.
    """

    def __init__(self, n_fibers: int, max_lag: int, origin_every: int = 1, start_frame: int = 0,
                 directions: str = "xyz", groups: int = 10):  # fmt: skip
        if max_lag < 1:
            raise AnalysisError("max_lag", f"must cover at least one frame interval, got {max_lag} frames")
        if origin_every < 1:
            raise AnalysisError("origin_every", f"must be at least one frame interval, got {origin_every} frames")
        if not directions or any(c not in _AXES for c in directions) or len(set(directions)) != len(directions):
            raise AnalysisError("directions", f"must be a non-empty subset of 'xyz', got {directions!r}")
        if not 2 <= groups <= n_fibers:
            raise AnalysisError("groups", f"must be between 2 and the number of fibers ({n_fibers}), got {groups}")
        self.n, self.max_lag, self.every, self.start = n_fibers, int(max_lag), int(origin_every), int(start_frame)
        self.dirs = [_AXES[c] for c in directions]
        self.groups = int(groups)
        self.onehot = np.zeros((n_fibers, groups))
        self.onehot[np.arange(n_fibers), np.arange(n_fibers) % groups] = 1.0
        slots = self.max_lag // self.every + 1
        self._r0 = np.zeros((slots, n_fibers, 3))
        self._p0 = np.zeros((slots, n_fibers, 3))
        self._c0 = np.zeros((slots, n_fibers, 3))
        self._k0 = np.full(slots, -(10**12), dtype=np.int64)
        self._n_origins = 0
        L, G = self.max_lag + 1, groups
        self.count = np.zeros((L, G))
        self.msd = np.zeros((L, G))
        self.msd_par = np.zeros((L, G))
        self.msd_perp = np.zeros((L, G))
        self.A = np.zeros((L, G, 9))
        self.B = np.zeros((L, G, 9))
        self._A0 = np.zeros((slots, G, 9))
        self._k = -1
        self._prev_r = self._prev_q = None
        self._body = np.zeros((n_fibers, 3))
        self._has_body = True

    def _group_sum(self, values: np.ndarray) -> np.ndarray:
        """(..., N) -> (..., G): sums over the fibers of each group."""
        return values @ self.onehot

    def _group_sum_tensor(self, values: np.ndarray) -> np.ndarray:
        """(..., N, c) -> (..., G, c): sums over the fibers of each group."""
        return np.einsum("...nc,ng->...gc", values, self.onehot)

    def add(self, unwrapped: np.ndarray, orientation: np.ndarray, quaternion: np.ndarray | None = None) -> None:
        """Add consecutive frames: unwrapped centres (F, N, 3), axes (F, N, 3), optional quaternions (F, N, 4)."""
        for f in range(unwrapped.shape[0]):
            self._add_frame(unwrapped[f], orientation[f], None if quaternion is None else quaternion[f])

    def _add_frame(self, r, p, q) -> None:
        self._k += 1
        k = self._k
        if q is None:
            self._has_body = False
        elif self._prev_r is not None:
            sign = np.where(np.sum(q * self._prev_q, axis=-1, keepdims=True) < 0, -1.0, 1.0)
            q_mid = self._prev_q + sign * q
            q_mid /= np.linalg.norm(q_mid, axis=-1, keepdims=True)
            self._body += np.einsum("nab,nb->na", rotation_matrix(q_mid), r - self._prev_r)
        self._prev_r, self._prev_q = r, q
        if k >= self.start and (k - self.start) % self.every == 0:
            slot = self._n_origins % self._k0.size
            self._r0[slot], self._p0[slot], self._c0[slot], self._k0[slot] = r, p, self._body, k
            self._A0[slot] = self._group_sum_tensor((p[:, :, None] * p[:, None, :]).reshape(self.n, 9))
            self._n_origins += 1
        lag = k - self._k0
        act = np.flatnonzero((lag >= 0) & (lag <= self.max_lag))
        if act.size == 0:
            return
        L = lag[act]
        d = r[None, :, self.dirs] - self._r0[act][:, :, self.dirs]
        self.msd[L] += self._group_sum(np.einsum("onk,onk->on", d, d))
        self.count[L] += self.onehot.sum(axis=0)
        if self._has_body:
            dc = self._body[None] - self._c0[act]
            self.msd_par[L] += self._group_sum(dc[:, :, 2] ** 2)
            self.msd_perp[L] += self._group_sum(dc[:, :, 0] ** 2 + dc[:, :, 1] ** 2)
        pp = (self._p0[act][:, :, :, None] * p[None, :, None, :]).reshape(act.size, self.n, 9)
        self.B[L] += self._group_sum_tensor(pp)
        self.A[L] += self._A0[act]

    @property
    def frames_seen(self) -> int:
        return self._k + 1

    @property
    def body_frame(self) -> bool:
        return self._has_body


def _trace_R(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """Tr(A^-1 B) for (..., 9) tensors (pseudo-inverse where A is singular, e.g. perfect alignment)."""
    A = A.reshape(A.shape[:-1] + (3, 3))
    B = B.reshape(B.shape[:-1] + (3, 3))
    R = np.linalg.pinv(A) @ B
    return np.trace(R, axis1=-2, axis2=-1), R


def _slope(t: np.ndarray, y: np.ndarray, through_origin: bool) -> np.ndarray:
    """Least-squares slope of y (n, ...) against t (n,), optionally through the origin."""
    t = t.reshape((-1,) + (1,) * (y.ndim - 1))
    if through_origin:
        return np.sum(t * y, axis=0) / np.sum(t * t, axis=0)
    tm, ym = t.mean(axis=0), y.mean(axis=0)
    return np.sum((t - tm) * (y - ym), axis=0) / np.sum((t - tm) ** 2, axis=0)


def _fit_windows(t: np.ndarray, trace: np.ndarray, fit_start: float, fit_end: float, trace_threshold: float):
    """Lags of the MSD fit (fit_start <= t <= fit_end) and of the D_R fit (t > 0 up to the first Tr R <= threshold)."""
    win = (t >= fit_start) & (t <= fit_end)
    below = np.flatnonzero((trace <= trace_threshold) | ~(trace > 0))
    stop = below[0] if below.size else trace.size
    return win, (np.arange(trace.size) < stop) & (t > 0)


def inertial_fit(lag, mass: float, aspect_ratio: float, *, fit_start: float = 0.0, fit_end=None,
                 trace_threshold: float = 0.3) -> dict[str, float]:  # fmt: skip
    """D_T* and D_R* that the fits of ``finish`` give for free fibers of reduced mass m* (appendix A) at these lags.

    The long-time diffusivities of a free Langevin particle do not depend on its mass; inertia delays the linear
    regime by the momentum relaxation times tau (physics.langevin.relaxation_times): per body axis the MSD is
    2 D_k (t - tau_k (1 - e^(-t/tau_k))), and Tr<R> = 3 exp(-2 D_R (t - tau_R (1 - e^(-t/tau_R)))) for Gaussian
    tumbling increments. Both hold to first order in D_R tau (the body frame turns little within tau). Fitting
    these curves over the analysis's own windows gives the bias of a measured D* against m* (Figs. A.1-A.2);
    1 for m* = 0. Units: t_s = 1/D_R.
    """
    t = np.asarray(lag, dtype=float)
    ref = short_time_diffusivities(aspect_ratio, 1.0)
    tau = relaxation_times(mass, aspect_ratio)
    msd = 2.0 * (ref["D_par0"] * ballistic_time(t, tau["par"]) + 2.0 * ref["D_perp0"] * ballistic_time(t, tau["perp"]))
    trace = 3.0 * np.exp(-2.0 * ref["D_R0"] * ballistic_time(t, tau["rot"]))
    win, rwin = _fit_windows(t, trace, fit_start, t[-1] if fit_end is None else float(fit_end), trace_threshold)
    d_t = _slope(t[win], msd[win], False) / 6.0
    d_r = -_slope(t[rwin], np.log(trace[rwin] / 3.0), True) / 2.0
    return {"D_T_norm": float(d_t / ref["D_T0"]), "D_R_norm": float(d_r / ref["D_R0"])}


def inertia_negligible_below(lag, aspect_ratio: float, tolerance: float = 0.01, **fit) -> float:
    """The largest m* (on a grid of 20 per decade, 1e-8 ... 1e4) up to which both fitted D_T* and D_R* of
    ``inertial_fit`` stay within ``tolerance`` of their inertialess values: where inertia may be neglected for
    measurements over these windows."""
    best = 0.0
    for m in np.logspace(-8, 4, 241):
        bias = inertial_fit(lag, float(m), aspect_ratio, **fit)
        if max(abs(bias["D_T_norm"] - 1.0), abs(bias["D_R_norm"] - 1.0)) > tolerance:
            break
        best = float(m)
    return best


def _estimate(full: float, per_group: np.ndarray) -> tuple[float, float]:
    g = per_group[np.isfinite(per_group)]
    sem = float(np.std(g, ddof=1) / np.sqrt(g.size)) if g.size >= 2 else float("nan")
    return float(full), sem


def finish(acc: DiffusionAccumulator, dt_frame: float, *, fit_start: float = 0.0, fit_end=None,
           trace_threshold: float = 0.3, aspect_ratio=None, rotational_diffusivity=None) -> xr.Dataset:  # fmt: skip
    """Turn an accumulator into MSD curves, <R>(t), fitted diffusivities and their normalised values."""
    lags = np.flatnonzero(acc.count.sum(axis=1) > 0)
    if lags.size < 2:
        raise AnalysisError("max_lag", "fewer than two lags have data: the trajectory is too short after 'start'")
    t = lags * dt_frame
    cnt, cnt_g = acc.count[lags].sum(axis=1), acc.count[lags]
    d = len(acc.dirs)
    msd, msd_g = acc.msd[lags].sum(axis=1) / cnt, acc.msd[lags] / cnt_g
    msd_par, msd_par_g = acc.msd_par[lags].sum(axis=1) / cnt, acc.msd_par[lags] / cnt_g
    msd_perp, msd_perp_g = acc.msd_perp[lags].sum(axis=1) / cnt, acc.msd_perp[lags] / cnt_g
    trace, R = _trace_R(acc.A[lags].sum(axis=1), acc.B[lags].sum(axis=1))
    trace_g, _ = _trace_R(acc.A[lags], acc.B[lags])
    fit_end = t[-1] if fit_end is None else float(fit_end)
    win, rwin = _fit_windows(t, trace, fit_start, fit_end, trace_threshold)
    if win.sum() < 2:
        raise AnalysisError(
            "fit_end", f"the window [{fit_start}, {fit_end}] holds fewer than two lags (lag step {dt_frame:g})"
        )
    res = {}
    res["D_T"] = _estimate(_slope(t[win], msd[win], False) / (2 * d), _slope(t[win], msd_g[win], False) / (2 * d))
    if acc.body_frame:
        res["D_par"] = _estimate(_slope(t[win], msd_par[win], False) / 2, _slope(t[win], msd_par_g[win], False) / 2)
        res["D_perp"] = _estimate(_slope(t[win], msd_perp[win], False) / 4, _slope(t[win], msd_perp_g[win], False) / 4)
    if rwin.sum() >= 1:
        with np.errstate(invalid="ignore", divide="ignore"):
            y, y_g = np.log(trace[rwin] / 3.0), np.log(trace_g[rwin] / 3.0)
        res["D_R"] = _estimate(-_slope(t[rwin], y, True) / 2, -_slope(t[rwin], y_g, True) / 2)
    else:
        res["D_R"] = (float("nan"), float("nan"))
    units = {"D_T": "b^2/t_s", "D_par": "b^2/t_s", "D_perp": "b^2/t_s", "D_R": "1/t_s"}
    eqs = {
        "D_T": "MSD = 2 d D_T t (Eq. 3.19)",
        "D_R": "Tr<R> = 3 exp(-2 D_R t) (Eqs. 3.20-3.21)",
        "D_par": "<dC_par^2> = 2 D_par t (body frame)",
        "D_perp": "<|dC_perp|^2> = 4 D_perp t (body frame)",
    }
    data = {
        "msd": ("lag", msd, {"units": "b^2", "equation": "<|r(t'+t) - r(t')|^2> over the chosen directions"}),
        "trace_R": ("lag", trace, {"units": "1", "equation": "Tr <p(t')p(t')>^-1 . <p(t')p(t'+t)> (Eq. 3.20)"}),
        "R": (("lag", "i", "j"), R, {"units": "1", "long_name": "aftereffect operator <R>(t)"}),
        "samples": ("lag", cnt, {"units": "1", "long_name": "fiber-origin pairs per lag"}),
    }
    if acc.body_frame:
        data["msd_par"] = ("lag", msd_par, {"units": "b^2", "long_name": "body-frame MSD along the fiber axis"})
        data["msd_perp"] = ("lag", msd_perp, {"units": "b^2", "long_name": "body-frame MSD normal to the fiber axis"})
    for name, (value, sem) in res.items():
        data[name] = ((), value, {"units": units[name], "equation": eqs[name]})
        data[f"{name}_sem"] = (
            (),
            sem,
            {"units": units[name], "estimate": f"std over {acc.groups} fiber groups / sqrt(groups)"},
        )
    attrs = {
        "analysis": "diffusion",
        "thesis": "Eqs. 2.133-2.135, 3.19-3.21; Fig. 3.2",
        "fit_start": float(fit_start),
        "fit_end": float(fit_end),
        "trace_threshold": float(trace_threshold),
        "directions": "".join("xyz"[k] for k in acc.dirs),
        "groups": acc.groups,
        "D_R_fit_end": float(t[rwin][-1]) if rwin.any() else float("nan"),
    }
    if aspect_ratio is not None and rotational_diffusivity is not None and rotational_diffusivity > 0:
        ref = short_time_diffusivities(aspect_ratio, rotational_diffusivity)
        for name, value in ref.items():
            data[name] = (
                (),
                value,
                {"units": "1/t_s" if name == "D_R0" else "b^2/t_s", "long_name": "isolated-fiber short-time value"},
            )
        data["D_T_norm"] = ((), res["D_T"][0] / ref["D_T0"], {"units": "1", "equation": "D_T* = D_T / D_T0 (Fig. 3.2)"})
        data["D_T_norm_sem"] = ((), res["D_T"][1] / ref["D_T0"], {"units": "1"})
        data["D_R_norm"] = ((), res["D_R"][0] / ref["D_R0"], {"units": "1", "equation": "D_R* = D_R / D_R0 (Fig. 3.2)"})
        data["D_R_norm_sem"] = ((), res["D_R"][1] / ref["D_R0"], {"units": "1"})
        attrs["rotational_diffusivity"] = float(rotational_diffusivity)
    return xr.Dataset(data, coords={"lag": ("lag", t, {"units": "t_s", "long_name": "lag time t"})}, attrs=attrs)


def frame_spacing(time) -> float:
    """The uniform spacing of frame times; refuses irregular frames, for which lags are ill-defined."""
    t = np.asarray(time, dtype=float)
    if t.size < 2:
        raise AnalysisError("trajectory", "diffusion needs at least two frames")
    dt = np.diff(t)
    if np.any(dt <= 0) or np.ptp(dt) > 1e-6 * np.mean(dt) + 1e-12:
        raise AnalysisError("trajectory", "frame times must be evenly spaced and increasing for the lag analysis")
    return float(np.mean(dt))


def to_frames(key: str, value, dt: float, default: int) -> int:
    """A time parameter (t_s) in whole frame intervals; None gives ``default``."""
    if value is None:
        return default
    n = round(float(value) / dt)
    if n < 0 or abs(n * dt - float(value)) > 1e-6 * max(abs(float(value)), dt):
        raise AnalysisError(key, f"must be a non-negative multiple of the frame spacing {dt:g}, got {value}")
    return n


def diffusivities(unwrapped_center, orientation, time, quaternion=None, *, max_lag=None, origin_every=None,
                  start: float = 0.0, fit_start: float = 0.0, fit_end=None, trace_threshold: float = 0.3,
                  directions: str = "xyz", groups: int = 10, aspect_ratio=None,
                  rotational_diffusivity=None) -> xr.Dataset:  # fmt: skip
    """D_T, D_R (and body-frame D_par, D_perp with quaternions) from frames (F, N, 3) at evenly spaced ``time``.

    max_lag and origin_every are times (default: half the analysed span, every frame); start is the first time
    origin. Returns MSD(t), Tr<R>(t), the fitted values with standard errors and, given the aspect ratio and
    D_R* (= D_R t_s), the short-time references and normalised D_T*, D_R*.
    """
    t = np.asarray(time, dtype=float)
    dt = frame_spacing(t)
    start_frame = int(np.searchsorted(t, start - 1e-9 * dt))
    span = t.size - 1 - start_frame
    acc = DiffusionAccumulator(
        np.asarray(unwrapped_center).shape[1], to_frames("max_lag", max_lag, dt, max(span // 2, 1)),
        to_frames("origin_every", origin_every, dt, 1), start_frame, directions, groups)  # fmt: skip
    acc.add(
        np.asarray(unwrapped_center, dtype=float),
        np.asarray(orientation, dtype=float),
        None if quaternion is None else np.asarray(quaternion, dtype=float),
    )
    return finish(
        acc,
        dt,
        fit_start=fit_start,
        fit_end=fit_end,
        trace_threshold=trace_threshold,
        aspect_ratio=aspect_ratio,
        rotational_diffusivity=rotational_diffusivity,
    )


class Diffusion(Analysis):
    """Kind ``diffusion``: a ``DiffusionAccumulator`` fed the whole trajectory, ``chunk`` frames at a time;
    over several runs the mean and Student-t 95% half-width of every scalar result."""

    name = "diffusion"
    description = "MSD, aftereffect operator, D_T, D_R (Eqs. 3.19-3.21)"
    parameters = (
        CHUNK,
        Parameter("start", "float", 0.0, "first time origin (t_s)", low=0.0),
        positive("max_lag", None, "longest lag (t_s); default half the span after start", type="float?"),
        positive("origin_every", None, "spacing of time origins (t_s); default every frame", type="float?"),
        Parameter("fit_start", "float", 0.0, "start of the MSD fit window (t_s)", low=0.0),
        positive("fit_end", None, "end of the MSD fit window (t_s, > fit_start); default max_lag", type="float?"),
        Parameter("trace_threshold", "float", 0.3, "D_R is fitted until Tr<R> first falls to this value",
                  low=0.0, high=1.0, low_open=True),
        Parameter("directions", "str", "xyz", "components of the MSD ('y' under shear)", letters="xyz"),
        count("groups", 10, "fiber groups for the standard errors", low=2),
        ROTATIONAL_DIFFUSIVITY,
    )  # fmt: skip
    ordered = (("fit_start", "fit_end", True),)
    needs = ("time", "unwrapped_center", "orientation")

    def _compute(self, traj):
        ds, meta, p = traj.ds, traj.meta, self.values
        time = traj.frame_values("time")
        dt = frame_spacing(time)
        start_frame = int(np.searchsorted(time, p["start"] - 1e-9 * dt))
        span = time.size - 1 - start_frame
        if span < 2:
            raise AnalysisError("start", f"leaves {span + 1} frames (the trajectory ends at t = {time[-1]:g})")
        acc = DiffusionAccumulator(ds.sizes["fiber"], to_frames("max_lag", p["max_lag"], dt, max(span // 2, 1)),
                                   to_frames("origin_every", p["origin_every"], dt, 1), start_frame, p["directions"],
                                   p["groups"])  # fmt: skip
        variables = ["unwrapped_center", "orientation"] + (["quaternion"] if "quaternion" in ds else [])
        for _, arrays, _ in traj.frames(variables, 1, p["chunk"]):
            acc.add(arrays["unwrapped_center"], arrays["orientation"], arrays.get("quaternion"))
        d_r = effective_rotational_diffusivity(meta, p["rotational_diffusivity"])
        return finish(acc, dt, fit_start=p["fit_start"], fit_end=p["fit_end"], trace_threshold=p["trace_threshold"],
                      aspect_ratio=meta.aspect_ratio, rotational_diffusivity=d_r if np.isfinite(d_r) else None)  # fmt: skip

    def _conclude(self, stacked):
        """Mean and Student-t 95% half-width over runs of every scalar result (diffusivities)."""
        out = {}
        for name, var in stacked.data_vars.items():
            if var.dims == ("run",) and np.issubdtype(var.dtype, np.floating) and not name.endswith("_sem"):
                mean, half = statistics.over_runs(var.values)
                out[f"{name}_mean"] = ((), float(mean), var.attrs)
                out[f"{name}_ci95"] = ((), float(half), {**var.attrs, "estimate": "95% Student-t half-width over runs"})
        return xr.Dataset(out)
