"""Where the explicit AB2 scheme fails: stability probes, the stability map, and a time-step suggestion.

A probe runs a scene (in memory, no files) for ``steps`` steps and reports whether it survived and, if not, how
it failed (``overlap``: the repulsion could not stop an approach within one step and pairs ran into each
other; ``orientation``: an axis turned by more than 0.5 rad in one step; ``nan``). The largest stable dt on a
ladder of time steps, scanned from small to large, is the scene's stability limit; ``stability_map`` tabulates
it against the repulsion stiffness (a_rep, f_rep) and the Peclet number.

Two mechanisms set the limit, and the map shows both. (1) Contact stiffness: linearising Eq. 2.28 at a gap h
gives a relaxation rate lambda = a_rep f(h) (1/Y^A_i + 1/Y^A_j); explicit AB2 needs lambda dt < 1, and f(h)
grows without bound as h decreases. (2) Resolution of the repulsion range: a Brownian step sqrt(2 D dt) that is
not small against 1/a_rep lets pairs jump deep into the wall in one step, where (1) then fails. Hence
dt_max ~ C / (a_rep^2 D_perp*) at rest (C ~ 0.036 measured for 3 <= a_rep <= 40, docs/stability_map.png) and a
weaker, f_rep-dependent bound under shear.

Linked fibers (suggest_flexible_dt) add two limits that are computed rather than probed, because beyond them a
run neither overlaps nor turns NaN: the bending/twisting modes (exact, enforced by the scene) and an attractive
contact at its equilibrium separation (physics/flexible.py, docs/flexible.md).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .physics.resistance import short_time_diffusivities
from .models import backend_for
from .engine.errors import BlowUp
from .scene import ConfigError, load_scene
from .step_laws import ACCURACY_K_BROWNIAN, ACCURACY_K_SHEAR, SHEAR_DOMINATED_PECLET, contact_range_inverse, round_down_one_digit

LADDER = tuple(float(f"{m}e{e}") for e in range(-7, -1) for m in (1, 2, 5))
"""Time steps tried, 1e-7 ... 5e-2."""


@dataclass
class Probe:
    dt: float
    stable: bool
    reason: str | None  # overlap | orientation | nan | None
    failed_at_step: int | None
    max_overlap: float


def probe(config: dict, dt: float, steps: int = 1500) -> Probe:
    """Run ``config`` with time step dt for ``steps`` steps in memory and report how it went. A flexible scene whose
    dt is beyond the elastic modes' limit is not run (the scene rejects it): reason ``elastic``."""
    cfg = {**config, "dt": dt, "t_end": dt * steps, "output": {"every": dt * steps, "series_every": max(1, steps // 50)}}
    try:
        scene = load_scene(cfg)
    except ConfigError as exc:
        if exc.key == "dt" and config.get("model") == "flexible":
            return Probe(dt, False, "elastic", 0, 0.0)
        raise
    backend = backend_for(scene)
    worst = 0.0
    try:
        for target in range(steps // 10, steps + 1, steps // 10):
            for rec in backend.advance(target):
                worst = max(worst, rec.max_overlap)
    except BlowUp as exc:
        return Probe(dt, False, exc.reason, exc.step, max(worst, scene.max_overlap))
    return Probe(dt, True, None, None, worst)


def largest_stable_dt(config: dict, steps: int = 1500, ladder=LADDER) -> tuple[float | None, list[Probe]]:
    """Bisect the ladder (stability is monotone in dt): the largest dt that survives ``steps`` steps.

    Returns (limit or None if even the smallest fails, probes in the order run; the last failing probe tells
    how the scheme breaks just beyond the limit).
    """
    probes: list[Probe] = []
    lo, hi = -1, len(ladder)  # ladder[lo] stable (or none), ladder[hi] unstable (or beyond the ladder)
    while hi - lo > 1:
        mid = (lo + hi) // 2
        pr = probe(config, ladder[mid], steps)
        probes.append(pr)
        if pr.stable:
            lo = mid
        else:
            hi = mid
    failing = [p for p in probes if not p.stable]
    probes.sort(key=lambda p: p.dt)
    if failing:  # keep the failure just above the limit last
        probes.remove(min(failing, key=lambda p: p.dt))
        probes.append(min(failing, key=lambda p: p.dt))
    return (ladder[lo] if lo >= 0 else None), probes


def stability_map(base: dict, a_rep=(5.0, 10.0, 20.0, 40.0), f_rep=(10.0, 150.0, 1000.0), peclet=(0.0, 1.0, 100.0), steps: int = 1500):
    """Largest stable dt over a grid of repulsion stiffness and Peclet number, with each failure's reason."""
    import xarray as xr

    limit = np.full((len(a_rep), len(f_rep), len(peclet)), np.nan)
    reason = np.full(limit.shape, "", dtype=object)
    for i, a in enumerate(a_rep):
        for j, f in enumerate(f_rep):
            for k, pe in enumerate(peclet):
                cfg = {**base, "peclet": pe, "interaction": {**base.get("interaction", {}), "a_rep": a, "f_rep": f}}
                best, probes = largest_stable_dt(cfg, steps)
                limit[i, j, k] = np.nan if best is None else best
                reason[i, j, k] = probes[-1].reason or "none (stable at the largest dt tried)"
    return xr.Dataset(
        {"dt_max": (("a_rep", "f_rep", "peclet"), limit, {"long_name": "largest stable dt*", "units": "t_s"}),
         "failure": (("a_rep", "f_rep", "peclet"), reason.astype(str), {"long_name": "how the next dt on the ladder failed"})},
        coords={"a_rep": list(a_rep), "f_rep": list(f_rep), "peclet": list(peclet)},
        attrs={"steps_per_probe": steps, "ladder": str(LADDER), "base_scene": repr(base)},
    )


def suggest_dt(config: dict, tolerance: float = 0.01, steps: int = 1500) -> dict:
    """A time step (and precision) for ``config``, by its model: SUGGEST_DT."""
    scene = load_scene(config)
    return SUGGEST_DT[scene.model](config, scene, tolerance, steps)


def suggest_rigid_dt(config: dict, scene, tolerance: float = 0.01, steps: int = 1500) -> dict:
    """A time step and precision for a rigid ``config``: safely inside the stability limit and inside the accuracy target.

    Stability: half the largest stable dt found by probing the scene itself (at most 400 fibers of it).
    Accuracy: the Brownian step must resolve the repulsion range (Eq. 2.28); the error of contact statistics is
    ~ K a_rep^2 D_perp* dt (= K delta^2/2, delta = a_rep sqrt(2 D_perp* dt) the Brownian step over the repulsion
    range), K measured against the speed-accuracy sweeps (docs/speed_accuracy.md):
    dt_acc = tolerance / (K a_rep^2 D_perp*), K = ACCURACY_K_BROWNIAN at rest and for Pe < 1e2, ACCURACY_K_SHEAR
    above, where the flow rather than the Brownian kicks drives the contacts. With no contact force (f_rep = f_att = 0)
    there is no such bound and the probed stability alone sets dt (contact_range_inverse). Precision: float32 (GPU) resolves
    positions to ~1e-7 of the box, ample unless the tolerance is below 1e-4.
    """
    probe_cfg = dict(config)
    if scene.n_fibers > 400:
        # keep the density: shrink the fiber count, the box follows from volume_fraction
        probe_cfg = {**probe_cfg, "n_fibers": 400, "volume_fraction": scene.volume_fraction}
        probe_cfg.pop("box", None)
    limit, probes = largest_stable_dt(probe_cfg, steps)
    d_perp = short_time_diffusivities(scene.aspect_ratio, max(scene.rotational_diffusivities))["D_perp0"]
    a = contact_range_inverse(scene.interaction)
    sheared = scene.time_scale == "shear" and min(scene.peclet) >= SHEAR_DOMINATED_PECLET
    k = ACCURACY_K_SHEAR if sheared else ACCURACY_K_BROWNIAN
    # AB2's calibration; the split integrator's errors were resolved to 2 s.e. only (planned_dt): its probed limit alone
    split = scene.integrator == "split"
    dt_accuracy = tolerance / (k * a * a * d_perp) if d_perp > 0 and a > 0 and not split else math.inf
    dt_stable = 0.5 * limit if limit else LADDER[0]
    dt = min(dt_stable, dt_accuracy)
    dt = round_down_one_digit(dt)
    return {"dt": dt, "dt_stability_limit": limit, "dt_accuracy": dt_accuracy, "precision": "float32" if tolerance >= 1e-4 else "float64",
            "probes": probes, "delta": a * math.sqrt(2 * d_perp * dt) if d_perp > 0 else 0.0, "accuracy_k": k,
            "accuracy_note": ("integrator split: no calibrated accuracy bound (measured within 2 standard errors of AB2,"
                              " 3-6 %, docs/speed_accuracy.md); half the probed limit" if split else None)}


def flexible_probe_config(config: dict, scene) -> dict:
    """The scene a flexible suggestion probes: sheared throughout (protocol none) in its densest box (Phi_max of a
    drying protocol), with at most 400 fibers at that volume fraction."""
    volume = float(np.prod(scene.box))
    if scene.protocol.drying:
        volume *= scene.protocol.box_scale(scene.protocol.times[2]) ** 3
    cfg = {k: v for k, v in config.items() if k not in ("box", "volume_fraction", "protocol", "init")}
    cfg.update(n_fibers=min(scene.n_fibers, 400), volume_fraction=scene.n_fibers * scene.fiber_volume / volume,
               protocol={"kind": "none"}, allow_small_box=True, shear_rate=scene.shear_rate or 1.0)
    return cfg


def suggest_flexible_dt(config: dict, scene, steps: int = 1500) -> dict:
    """A time step for a linked-fiber scene: half the smallest of three stability limits of the explicit AB2 step.

    (1) the bending and twisting modes, exact (physics.flexible.elastic_stability_limit); (2) an attractive contact
    at its equilibrium separation (physics.flexible.contact_stability_limit); neither fails loudly beyond its limit,
    which is why they are computed, not probed; (3) the largest dt on the ladder that survives ``steps`` steps of
    the scene in its densest, sheared state (flexible_probe_config), which catches repulsive collisions. The model
    is non-Brownian and its dt error has no calibrated constant, so no accuracy bound enters here; the tolerance is
    met by measurement instead (check_flexible_accuracy: dt against dt / 2). Precision: float64, the only one the flexible model runs in.

    Known to be optimistic for attractive scenes that flocculate later than the probe runs: a segment held by z
    contacts has up to z times the single-contact rate (Gershgorin), and the Ch. 4 default at Phi_max = 0.04 failed
    at dt = 4e-4 (0.25 of the single-contact limit) after forming flocs, while 1500 probe steps passed at 5e-4.
    The result's ``caution`` says so.
    """
    dt_elastic, dt_contact = scene.elastic_dt_limit, scene.contact_dt_limit
    ladder = tuple(d for d in LADDER if d <= dt_elastic)
    limit, probes = largest_stable_dt(flexible_probe_config(config, scene), steps, ladder=ladder)
    # stable at the ladder's top: the run found no limit below the elastic one
    probed = math.inf if limit == ladder[-1] else (limit or LADDER[0])
    limits = {"elastic modes": dt_elastic, "attractive contact": dt_contact, "probed run": probed}
    binding = min(limits, key=limits.get)
    dt = round_down_one_digit(0.5 * limits[binding])
    caution = None
    if math.isfinite(dt_contact):
        caution = (f"attractive scene: flocs that form after the probe's {steps} steps hold segments by several contacts,"
                   f" each adding to the stiffness (z contacts: up to z x the rate); dt = {round_down_one_digit(dt_contact / 8):g}, half the"
                   f" limit for 4 contacts per segment, held where the Ch. 4 default failed at twice it (docs/flexible.md)")
    return {"dt": dt, "dt_stability_limit": limit, "dt_elastic": dt_elastic, "dt_contact": dt_contact,
            "binding": binding, "dt_accuracy": None, "precision": "float64", "probes": probes, "caution": caution}


@dataclass
class AccuracyCheck:
    """dt against dt/2 on one scene: the paired relative difference of each observable and its standard error."""
    dt: float
    difference: dict[str, float]  # |mean(dt) - mean(dt/2)| / |mean(dt/2)|
    difference_sem: dict[str, float]
    failure: str | None = None

    @property
    def error_bound(self) -> dict[str, float]:
        """An upper bound of the relative error at dt: ERROR_PER_HALVING x (difference + 2 standard errors)."""
        return {k: ERROR_PER_HALVING * (d + 2 * self.difference_sem[k]) for k, d in self.difference.items()}

    def within(self, tolerance: float) -> bool:
        """The run completed at both steps, something was measured, and every bound is within the tolerance."""
        return self.failure is None and bool(self.difference) and max(self.error_bound.values()) <= tolerance


ERROR_PER_HALVING = 2.0
"""error(dt) / |value(dt) - value(dt/2)| for a first-order error (the Richardson factor 2^p/(2^p - 1) at p = 1).
AB2 is second order (4/3) for smooth dynamics, but friction breaking and contact formation are events that a step
resolves only to O(dt); p = 1 is the safe side. Scene (e) of docs/speed_accuracy.md: eta_r +0.26 % at 1e-4 and
+0.45 % at 2e-4 against 5e-5, about first order."""
ACCURACY_OBSERVABLES = ("eta_r", "E_elas")


def flexible_accuracy_check(config: dict, scene, dt: float, strain: float = 1.0, skip: float = 0.25) -> AccuracyCheck:
    """Run the scene the flexible suggestion probes (flexible_probe_config: densest box, sheared) from one start
    at dt and dt/2 for ``skip`` + ``strain`` and compare eta_r and the stored elastic energy E_elas (Eq. 4.11).

    The model is non-Brownian, so the two runs follow nearly the same path and their sample-by-sample difference
    (speed_accuracy.difference_sem) resolves a time-step error far below the fluctuations of either run. An
    observable whose dt/2 mean is not resolved from zero (E_elas of straight fibers without friction) has no
    relative error and is left out.
    """
    from .speed_accuracy import difference_sem, suspension_scene

    probe_cfg = flexible_probe_config(config, scene)
    rate = probe_cfg["shear_rate"]
    coarse, fine = (suspension_scene(probe_cfg, d, strain / rate, skip / rate) for d in (dt, 0.5 * dt))
    failed = coarse.failure or fine.failure
    if failed:
        return AccuracyCheck(dt, {}, {}, failure=f"dt = {dt:g}: {coarse.failure}" if coarse.failure else f"dt/2: {fine.failure}")
    difference, sem = {}, {}
    for k in ACCURACY_OBSERVABLES:
        ref, ref_sem = fine.values.get(k), fine.errors.get(k)
        if ref is None or not abs(ref) > 2 * ref_sem:
            continue
        difference[k] = abs(coarse.values[k] - ref) / abs(ref)
        sem[k] = difference_sem(coarse.series[k], fine.series[k], coarse.errors[k], ref_sem) / abs(ref)
    return AccuracyCheck(dt, difference, sem)


def check_flexible_accuracy(config: dict, scene, dt: float, tolerance: float, halvings: int = 3, **run) -> tuple[float | None, list[AccuracyCheck]]:
    """Halve dt from the stability-based suggestion until the measured error (flexible_accuracy_check) is within
    ``tolerance``; at most ``halvings`` halvings. Returns (the first dt that meets it, or None, and the checks)."""
    checks = []
    for _ in range(halvings + 1):
        check = flexible_accuracy_check(config, scene, dt, **run)
        checks.append(check)
        if check.within(tolerance):
            return dt, checks
        dt = round_down_one_digit(0.5 * dt)
    return None, checks


SUGGEST_DT = {
    "rigid": suggest_rigid_dt,
    "flexible": lambda config, scene, tolerance, steps: suggest_flexible_dt(config, scene, steps),  # accuracy measured
}
"""A scene's model -> how its time step is chosen (the linked fibers' accuracy is measured by
check_flexible_accuracy, not set by a tolerance)."""
