"""Speed against accuracy: reference scenes swept over dt (and backend/precision), error against a converged
reference with statistical error bars, wall time and fiber-steps/s; failures are recorded, not hidden.

Each scene is a small function of dt that runs in memory (no files) and returns measured observables with
their standard errors. The reference of a scene is its smallest dt (or an exact value where one exists), so
the error column is |value - reference| with the combined standard error beside it: a difference within
two standard errors is noise, not bias.
"""
from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field

import numpy as np

from .models import backend_for
from .engine.errors import BlowUp
from .engine.state import State
from .physics import quaternion
from .physics.forces import CONTACT_CUTOFF
from .scene import load_scene


@dataclass
class Measurement:
    dt: float
    wall_s: float
    fiber_steps: int
    values: dict[str, float] = field(default_factory=dict)
    errors: dict[str, float] = field(default_factory=dict)  # standard errors
    failure: str | None = None
    series: dict[str, np.ndarray] = field(default_factory=dict)  # the sampled values behind a blocked mean
    deterministic: bool = False  # no Brownian kicks: runs at two dt from one start follow nearly the same path

    @property
    def fiber_steps_per_s(self) -> float:
        return self.fiber_steps / max(self.wall_s, 1e-12)


def jeffery_period(times: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Periods from the upward zero crossings of p_x (twice per orbit p passes the gradient axis; once upwards)."""
    x = p[:, 0]
    k = np.nonzero((x[:-1] < 0) & (x[1:] >= 0))[0]
    t_cross = times[k] - x[k] * (times[k + 1] - times[k]) / (x[k + 1] - x[k])
    return np.diff(t_cross)


def _advance(backend, target: int, records: list | None = None):
    out = backend.advance(target)
    if records is not None:
        records.extend(out)


def jeffery_scene(dt: float, backend_name: str = "numpy", precision: str = "float64", aspect_ratio: float = 10.0) -> Measurement:
    """(a) An isolated non-Brownian fiber in shear: the Jeffery period, exact reference 2 pi (r_e + 1/r_e)."""
    sc = load_scene({"aspect_ratio": aspect_ratio, "n_fibers": 1, "box": [30 * aspect_ratio] * 3, "peclet": 1.0,
                     "brownian": False, "dt": dt, "t_end": 1.0, "output": {"every": dt, "series_every": 10**6},
                     "interaction": {"f_rep": 0.0, "f_att": 0.0}, "backend": backend_name, "precision": precision})
    period = sc.resistance.jeffery_period
    p0 = np.array([[0.4, 0.5, 0.6]]) / np.linalg.norm([0.4, 0.5, 0.6])
    st = State.fresh(np.zeros((1, 1, 3)), quaternion.from_axis(p0)[None], np.array([sc.box]))
    b = backend_for(sc, st)
    n = int(math.ceil(2.3 * period / dt))
    ps = np.empty((n, 3))
    t0 = time.perf_counter()
    for k in range(n):
        b.advance(k + 1)
        ps[k] = b.state.orientation[0, 0]
    wall = time.perf_counter() - t0
    periods = jeffery_period(dt * np.arange(1, n + 1), ps)
    value = float(np.mean(periods)) if periods.size else math.nan
    return Measurement(dt, wall, n, {"jeffery_period": value}, {"jeffery_period": 0.0},
                       None if periods.size else "no full orbit")


def suspension_scene(config: dict, dt: float, t_run: float, t_skip: float, frames: int = 50) -> Measurement:
    """Run a suspension for t_skip + t_run; measure S, the largest overlap, eta_r (if sheared) and the short-time
    D_T*, D_R* (only at rest: under shear the aftereffect operator mixes in the flow's rotation)."""
    from .analysis.diffusion import diffusivities

    every = max(1, int(round(t_run / frames / dt)))
    n_skip = int(round(t_skip / dt))
    n_run = every * frames
    cfg = {**config, "dt": dt, "t_end": dt * (n_skip + n_run), "output": {"every": dt * every, "series_every": every}}
    sc = load_scene(cfg)
    b = backend_for(sc)
    records = []
    t0 = time.perf_counter()
    try:
        _advance(b, n_skip)
        centers, axes, quats, times = [], [], [], []
        for f in range(frames + 1):
            if f:
                _advance(b, n_skip + f * every, records)
            centers.append(b.state.unwrapped_position[0].copy())
            axes.append(b.state.orientation[0].copy())
            quats.append(b.state.quaternion[0].copy())
            times.append(b.state.step * dt)
    except BlowUp as exc:
        return Measurement(dt, time.perf_counter() - t0, b.state.step * sc.n_fibers, failure=f"{exc.reason} at step {exc.step}")
    wall = time.perf_counter() - t0
    values, errors = {}, {}
    series = {"S": np.array([r.order_S for r in records]),
              # contact pressure -tr(sigma_virial)/3 (eta0/t_s): a static contact statistic, the most dt-sensitive at rest
              "P_c": np.array([-(r.stress_virial[0] + r.stress_virial[3] + r.stress_virial[5]) / 3.0 for r in records])}
    if hasattr(records[0], "elastic_energy"):  # linked fibers: mean stored elastic energy per fiber (Eq. 4.11)
        series["E_elas"] = np.array([r.elastic_energy for r in records])
    overlap = np.array([r.max_overlap for r in records])
    values["max_overlap"], errors["max_overlap"] = float(overlap.max()), 0.0
    rate = sc.shear_rates[0]
    if rate > 0:
        series["eta_r"] = 1.0 + np.array([r.stress[2] for r in records]) / rate
    for name, x in series.items():
        values[name], errors[name] = _blocked(x)
    if sc.brownian and rate == 0:
        d = diffusivities(np.array(centers), np.array(axes), np.array(times), np.array(quats),
                          aspect_ratio=sc.aspect_ratio, rotational_diffusivity=sc.rotational_diffusivities[0])
        for name in ("D_T_norm", "D_R_norm"):
            values[name] = float(d[name])
            errors[name] = float(d[name + "_sem"])
    return Measurement(dt, wall, (n_skip + n_run) * sc.n_fibers, values, errors, series=series, deterministic=not sc.brownian)


def _blocked(x: np.ndarray, blocks: int = 5) -> tuple[float, float]:
    """Mean and standard error from `blocks` contiguous blocks (correlated series)."""
    x = np.asarray(x, dtype=float)
    if x.size < blocks:
        return float(np.mean(x)), math.nan
    means = np.array([m.mean() for m in np.array_split(x, blocks)])
    return float(means.mean()), float(means.std(ddof=1) / math.sqrt(blocks))


def difference_sem(series, reference_series, sem: float, reference_sem: float) -> float:
    """Standard error of mean(series) - mean(reference_series): the blocked error of the sample-by-sample difference
    where both were sampled at the same times (deterministic runs from one start stay correlated, and the pairing
    removes the fluctuations they share), else (no reference samples given) the two errors combined."""
    a = None if series is None else np.asarray(series, dtype=float)
    b = None if reference_series is None else np.asarray(reference_series, dtype=float)
    if a is not None and b is not None and a.shape == b.shape and np.all(np.isfinite(a)) and np.all(np.isfinite(b)):
        return _blocked(a - b)[1]
    return math.hypot(sem, reference_sem)


THESIS_LAW = {"f_rep": 150.0, "a_rep": 20.0, "f_att": 0.0, "a_att": 35.0, "cutoff": CONTACT_CUTOFF}

SCENES = {
    # name: (description, kind, config, dts, t_run, t_skip)
    "jeffery": ("(a) isolated non-Brownian fiber, r_p = 10: Jeffery period", "jeffery", {"aspect_ratio": 10.0},
                (0.3, 0.1, 0.03, 0.01, 0.003), None, None),
    # phi = 0.15 rather than the 0.3: random addition (with its 0.2 b gap) jams near 0.2 at r_p = 5 and an
    # aligned lattice start does not become isotropic within a CPU-sized run (the aftereffect operator is then
    # ill-conditioned)
    "diffusion": ("(b) r_p = 5, phi = 0.15 at rest (random start): short-time D_T*, D_R*", "suspension",
                  {"aspect_ratio": 5.0, "n_fibers": 250, "volume_fraction": 0.15, "init": "random", "peclet": 0.0,
                   "interaction": THESIS_LAW, "seed": 1},
                  (1e-6, 2e-6, 5e-6, 1e-5, 2e-5), 0.01, 0.002),
    "rheology_pe1": ("(c) r_p = 14, phi = 0.044, Pe = 1: eta_r, S", "suspension",
                     {"aspect_ratio": 14.0, "n_fibers": 290, "volume_fraction": 0.044, "peclet": 1.0,
                      "interaction": THESIS_LAW, "seed": 1},
                     (1e-6, 2e-6, 5e-6, 1e-5, 2e-5), 0.02, 0.002),
    "rheology_pe1000": ("(c) r_p = 14, phi = 0.044, Pe = 1e3: eta_r, S", "suspension",
                        {"aspect_ratio": 14.0, "n_fibers": 290, "volume_fraction": 0.044, "peclet": 1000.0,
                         "interaction": THESIS_LAW, "seed": 1},
                        (1e-5, 1e-4, 1e-3, 3e-3, 1e-2), 2.0, 0.5),
    "solid": ("(d) r_p = 5, phi = 0.6 lattice at rest: order and overlaps", "suspension",
              # box chosen so that three rods fit along x and the square lattice spacing is 2.14 b: phi = 0.600
              {"aspect_ratio": 5.0, "n_fibers": 555, "box": [36.6, 30.0, 30.0], "init": "lattice", "peclet": 0.0,
               "interaction": THESIS_LAW, "seed": 1},
              (1e-6, 2e-6, 5e-6, 1e-5), 0.005, 0.001),
    # the chapter-4 default's fibers and law (config/config.yaml: r_p = 20, 4 segments, Eq. 4.4 lengths x 4), never
    # dried, at twice its Phi_min; the linked-fiber limits are 1.6e-3 (attractive contact) and 5.1e-3 (elastic)
    "flexible": ("(e) linked fibers r_p = 20 x 4 segments, Phi = 0.02, mu = 15, A_N = 50, sheared: eta_r, E_elas",
                 "suspension",
                 {"model": "flexible", "aspect_ratio": 20.0, "segments": 4, "bend_angle": 0.6, "stiffness": 0.05,
                  "n_fibers": 48, "volume_fraction": 0.02, "friction": 15.0, "attraction": 50.0,
                  "cutoffs": {"friction": 1.32, "normal": 2.64}, "interaction": {"f_rep": 150.0, "a_rep": 5.0, "a_att": 2.1875},
                  "allow_small_box": True, "seed": 1},
                 (5e-5, 1e-4, 2e-4, 5e-4, 1e-3), 2.0, 0.5),
}
SPLIT_DTS = {
    # the ladders of the split integrator (docs/speed_accuracy.md, "The split integrator"): from AB2's largest stable
    # dt up to and past the split's own limit (stability map: 2e-4 at rest; the solid 5e-5; scene (c) 2e-5)
    "diffusion": (1e-5, 2e-5, 5e-5, 1e-4, 2e-4, 5e-4),
    "rheology_pe1": (5e-6, 1e-5, 2e-5, 5e-5),
    "solid": (1e-5, 2e-5, 5e-5, 1e-4),
}
"""The scenes swept with ``integrator: split`` beside AB2 (speed_accuracy_split in the workflow) and their dt."""
THESIS_DT = 1e-6
"""The thesis's dt* for chapter 3 (rigid); chapter 4 (linked fibers) used THESIS_DT_FLEXIBLE."""
THESIS_DT_FLEXIBLE = 1e-4
OBSERVABLES = {
    "jeffery": ("jeffery_period",),
    "diffusion": ("D_T_norm", "D_R_norm", "S", "P_c"),
    "rheology_pe1": ("eta_r", "S"),
    "rheology_pe1000": ("eta_r", "S"),
    "solid": ("S", "max_overlap"),  # an aligned solid barely rotates: its aftereffect operator is ill-conditioned
    "flexible": ("eta_r", "E_elas", "S"),
}


def machine(backend: str) -> str:
    """The card a cupy sweep ran on (its CUDA device name), else 'CPU (n cores)'."""
    if backend == "cupy":
        import cupy

        return cupy.cuda.runtime.getDeviceProperties(cupy.cuda.Device().id)["name"].decode()
    return f"CPU ({os.cpu_count()} cores)"


def sweep(name: str, dts=None, backend: str = "numpy", precision: str = "float64", integrator: str = "ab2"):
    """Run one reference scene over its dt ladder (SPLIT_DTS's for the split integrator) on ``backend`` in
    ``precision`` with ``integrator`` (scene key, the rigid scenes: ab2 or split); returns an xarray Dataset (dims: dt). The reference of the errors is the smallest completed dt of the same sweep, so a float32 or GPU
    sweep is compared with itself; compare sweeps with each other through their reference values."""
    import xarray as xr

    description, kind, config, default_dts, t_run, t_skip = SCENES[name]
    if integrator == "split" and name in SPLIT_DTS:
        default_dts = SPLIT_DTS[name]
    dts = tuple(dts or default_dts)
    results = []
    for dt in sorted(dts):
        if kind == "jeffery":
            results.append(jeffery_scene(dt, backend, precision, aspect_ratio=config["aspect_ratio"]))
        else:
            extra = {} if integrator == "ab2" else {"integrator": integrator}
            results.append(suspension_scene({**config, "backend": backend, "precision": precision, **extra}, dt, t_run, t_skip))
    names = [k for k in OBSERVABLES[name] if any(k in m.values for m in results)]
    data = {
        "wall_s": ("dt", [m.wall_s for m in results], {"units": "s", "long_name": "wall time of the run"}),
        "fiber_steps_per_s": ("dt", [m.fiber_steps_per_s for m in results], {"units": "1/s"}),
        "failure": ("dt", [m.failure or "" for m in results], {"long_name": "empty if the run completed"}),
    }
    if kind == "jeffery":
        from .physics.resistance import resistance_functions

        reference = {"jeffery_period": (resistance_functions(config["aspect_ratio"]).jeffery_period, 0.0)}
        reference_note = "exact: 2 pi (r_e + 1/r_e)"
        ref = None
    else:
        ok = [m for m in results if m.failure is None]
        ref = min(ok, key=lambda m: m.dt) if ok else None
        reference = {k: (ref.values.get(k, math.nan), ref.errors.get(k, math.nan)) for k in names} if ref else {}
        reference_note = f"the smallest dt that completed ({ref.dt:g})" if ref else "no run completed"
    samples = max((len(x) for m in results for x in m.series.values()), default=0)
    # pair the samples only without Brownian kicks: with them, runs at two dt get different kicks and their
    # difference drifts over the run (a random walk from the common start), which 5 blocks cannot resolve
    paired = ref is not None and ref.deterministic
    for k in names:
        v = np.array([m.values.get(k, math.nan) for m in results])
        e = np.array([m.errors.get(k, math.nan) for m in results])
        r, re = reference.get(k, (math.nan, math.nan))
        data[f"{k}"] = ("dt", v, {"long_name": k})
        data[f"{k}_sem"] = ("dt", e, {"long_name": f"standard error of {k}"})
        data[f"{k}_error"] = ("dt", np.abs(v - r) / abs(r) if r else np.abs(v - r), {"long_name": f"relative error of {k} against the reference"})
        ref_series = ref.series.get(k) if paired else None
        diff_sem = np.array([difference_sem(m.series.get(k), ref_series, ek, re) for m, ek in zip(results, e)])
        data[f"{k}_error_sem"] = ("dt", diff_sem / abs(r) if r else diff_sem,
                                  {"long_name": "standard error of that difference (paired samples where both have them)"})
        data[f"{k}_reference"] = ((), r)
        if any(k in m.series for m in results):
            table = np.full((len(results), samples), np.nan)
            for row, m in zip(table, results):
                x = m.series.get(k, np.zeros(0))
                row[: len(x)] = x
            data[f"{k}_series"] = (("dt", "sample"), table, {"long_name": f"the samples of {k} behind its mean"})
    return xr.Dataset(data, coords={"dt": list(sorted(dts))},
                      attrs={"scene": name, "description": description, "reference": reference_note,
                             "thesis_dt": THESIS_DT_FLEXIBLE if config.get("model") == "flexible" else THESIS_DT,
                             "config": repr(config), "t_run": str(t_run), "t_skip": str(t_skip),
                             "backend": backend, "precision": precision, "machine": machine(backend), "integrator": integrator,
                             "paired_errors": "yes" if paired else "no"})
