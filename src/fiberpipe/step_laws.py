"""The measured time-step laws of the rigid model's integrators, and the planned time step of a point: what the
planner, the cost report, suggest-dt and the run log use without running anything (the probes that measured
them are stability.py's; docs/speed_accuracy.md and docs/stability_map.png hold the data).

Two mechanisms set AB2's limit. (1) Contact stiffness: linearising Eq. 2.28 at a gap h gives a relaxation rate
lambda = a_rep f(h) (1/Y^A_i + 1/Y^A_j); explicit AB2 needs lambda dt < 1, and f(h) grows without bound as h
decreases. (2) Resolution of the repulsion range: a Brownian step sqrt(2 D dt) that is not small against 1/a_rep
lets pairs jump deep into the wall in one step, where (1) then fails. Hence dt_max ~ C / (a_rep^2 D_perp*) at rest
and a weaker, f_rep-dependent bound under shear. The ``split`` integrator removes (1); its limit is (2)'s alone.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from .physics.resistance import short_time_diffusivities
from .scene_common import ROTATIONAL_TIME_SCALE_BELOW_PECLET


def round_down_one_digit(x: float) -> float:
    """x rounded down to one significant digit (9.9e-4 -> 9e-4), so that a suggestion never exceeds its bounds."""
    exponent = math.floor(math.log10(x))
    return float(f"{math.floor(x / 10.0**exponent * (1.0 + 1e-12))}e{exponent}")


ACCURACY_K_BROWNIAN = 2.0
"""Relative error of contact statistics per unit a_rep^2 D_perp* dt where Brownian steps drive the contacts (at rest,
or Pe < 1e2). Measured at rest (docs/speed_accuracy.md): K = 1.2 +- 1.2 (contact pressure) and 0.2 +- 1.0 (D_T*)
with the thesis law at dt = 1e-5; 0.5 +- 0.7 (contact pressure, dt = 2e-4) and 1.9 +- 4.6 (D_T*, dt = 1e-4) with the
default law; only D_T* at the default law's stability limit (2e-4) is larger, K ~ 6 +- 3, where half that limit
binds instead. 2 keeps the bound on the safe side of these."""
ACCURACY_K_SHEAR = 0.35
"""The same for Pe >= SHEAR_DOMINATED_PECLET (t_s = 1/shear rate): at Pe = 1e3 (r_p = 14, phi = 0.044, thesis law)
eta_r is within 0.16 % +- 0.55 % of its dt = 1e-4 value at dt = 1e-3, where K = 2 predicts 7 %: K <= 0.35 (95 %)."""
SHEAR_DOMINATED_PECLET = 100.0


def contact_range_inverse(interaction) -> float:
    """1/range of the contact law that acts: a_rep with the repulsion on, else sqrt(a_att) for the Gaussian attraction
    alone (exp(-a_att h^2), Eq. 2.28), else 0 (no contact force: nothing for the Brownian step to resolve)."""
    if interaction.f_rep > 0:
        return interaction.a_rep
    if interaction.f_att > 0:
        return math.sqrt(interaction.a_att)
    return 0.0


STABILITY_C_BROWNIAN = 0.036
"""dt_max a_rep^2 D_perp* where Brownian steps set the limit (the law of the module docstring): 0.026 - 0.071 over
the stability map's rows with Brownian binding (docs/stability_map.csv: a_rep 3 - 40 at rest and Pe 1, a_rep >= 20
at Pe 100; the ladder quantises each limit down by up to 2.5x), 0.074 for scene (c) of docs/speed_accuracy.md
(r_p = 14, Pe = 1, stable at 2e-6). The plan takes half of it, so its steps stay below every measured limit."""
STABILITY_C_SHEAR = 0.5
"""dt_max a_rep gamma_dot* L where the flow drives pairs into contact: scene (c) of docs/speed_accuracy.md (r_p = 14,
Pe = 1e3, thesis law) is stable at a_rep gamma* L dt = 0.56 and fails at 1.7. Valid for laws like the thesis's
(a_rep >= 10, f_rep <= 150; tests/test_planned_dt.py against every such row of the map): softer or much stronger
ones fail earlier under shear through the f_rep-dependent contact stiffness (the map's a_rep <= 5 and f_rep = 1000
rows at Pe = 100), which the plan does not model; use ``timestep.dt`` there."""
PLANNED_STIFF_A_REP = 10.0
SPLIT_STABILITY_C_BROWNIAN = 7e-4
"""dt_max D_perp* of the ``split`` integrator (engine/integrator.py) where Brownian steps drive the contacts: its
contacts cannot run away, but a Brownian step sqrt(2 D dt) is stopped only after an overlap of several times its
size, so the largest overlap grows with dt until it reaches max_overlap; the bound does not depend on a_rep.
Measured (docs/speed_accuracy.md, "The split integrator"): the r_p = 5, phi = 0.6 solid at rest is stable at 5e-5
and fails at 1e-4 (D_perp* = 14.3: 7e-4); the phi = 0.15 suspension is stable at 5e-4 and beyond."""
SPLIT_MEASURED_RANGE = "r_p = 5 (phi 0.15 and the phi = 0.6 solid) at rest and r_p = 14, phi = 0.044 at Pe = 1"
"""Where the split integrator was measured against AB2 (docs/speed_accuracy.md); the run log names it."""
SPLIT_MEASURED_MAX_PECLET = 1.0
"""The largest Pe at which the split integrator was measured against AB2 (SPLIT_MEASURED_RANGE)."""


def automatic_integrator(peclet: float, mass: float = 0.0, brownian: bool = True) -> str:
    """The integrator that ``integrator: auto`` of the workflow gives a point: ``split`` where it was measured against
    AB2 (Brownian, inertialess, Pe <= SPLIT_MEASURED_MAX_PECLET, at rest included), else ``ab2`` (the inertial
    model's own update, and sheared runs beyond Pe = 1, where AB2's shear law binds or its accuracy bound was
    calibrated)."""
    return "split" if (brownian and not mass and peclet <= SPLIT_MEASURED_MAX_PECLET) else "ab2"


@dataclass
class PlannedStep:
    dt: float
    binding: str  # "Brownian stability", "shear stability", "accuracy" or "cap"
    limits: dict[str, float]


def isolated_perpendicular_diffusivity(aspect_ratio: float, peclet: float, brownian: bool = True) -> float:
    """D_perp* of an isolated fiber in the scene's time unit (0 without Brownian motion): what the Brownian
    stability and accuracy laws scale with."""
    d_r = isolated_rotational_diffusivity(peclet) if brownian else 0.0
    return short_time_diffusivities(aspect_ratio, d_r)["D_perp0"]


def stability_law(aspect_ratio: float, peclet: float, a_rep: float, f_rep: float, brownian: bool = True) -> dict[str, float]:
    """The measured AB2 stability limits of a rigid scene (the laws above), by mechanism; {} without repulsion."""
    if f_rep <= 0:
        return {}
    low = peclet < ROTATIONAL_TIME_SCALE_BELOW_PECLET
    d_perp = isolated_perpendicular_diffusivity(aspect_ratio, peclet, brownian)
    shear = (peclet if low else 1.0) if peclet > 0 else 0.0
    out = {}
    if d_perp > 0:
        out["Brownian stability"] = STABILITY_C_BROWNIAN / (a_rep * a_rep * d_perp)
    if shear > 0:
        out["shear stability"] = STABILITY_C_SHEAR / (a_rep * shear * 2.0 * aspect_ratio)
    return out


def split_stability_law(aspect_ratio: float, peclet: float, brownian: bool = True) -> dict[str, float]:
    """The measured stability limit of the ``split`` integrator by mechanism (SPLIT_STABILITY_C_BROWNIAN); {} without
    noise. The flow's approach under strong shear was not measured with it: planned_dt keeps AB2's shear law there."""
    d_perp = isolated_perpendicular_diffusivity(aspect_ratio, peclet, brownian)
    return {"split Brownian stability": SPLIT_STABILITY_C_BROWNIAN / d_perp} if d_perp > 0 else {}


def split_range_warning(scene) -> str | None:
    """A warning for the run log when a scene runs the split integrator beyond its measured limit or outside the
    regimes where it was measured against AB2; None where it is inside."""
    if getattr(scene, "integrator", "ab2") != "split" or scene.interaction.f_rep <= 0:
        return None
    pe = max(scene.peclet)
    it = scene.interaction
    law = integrator_stability_law(scene.aspect_ratio, pe, it.a_rep, it.f_rep, scene.brownian, "split")
    law.pop("shear stability", None)  # AB2's, not measured with split
    notes = []
    if law and scene.dt > min(law.values()):
        why = min(law, key=law.get)
        notes.append(f"dt = {scene.dt:g} exceeds its measured stability limit {law[why]:.1e} ({why}; SPLIT_STABILITY_C_BROWNIAN"
                     f" {SPLIT_STABILITY_C_BROWNIAN:g} / D_perp*, or AB2's contact law where larger): expect runaway overlaps")
    if pe > SPLIT_MEASURED_MAX_PECLET or not scene.brownian:
        notes.append(f"Pe = {pe:g}{'' if scene.brownian else ', non-Brownian'} is outside the regimes where it was measured"
                     f" against AB2 ({SPLIT_MEASURED_RANGE})")
    if not notes:
        return None
    return "warning: integrator split: " + "; ".join(notes) + " (docs/speed_accuracy.md, 'The split integrator')"


def integrator_stability_law(aspect_ratio: float, peclet: float, a_rep: float, f_rep: float, brownian: bool = True,
                             integrator: str = "ab2") -> dict[str, float]:
    """The measured stability limits of ``integrator`` by mechanism: AB2's (:func:`stability_law`), or for
    ``split`` the larger of its Brownian law (:func:`split_stability_law`) and AB2's contact law in place of the
    latter, AB2's shear law kept (not measured with split). The larger: the split is never less stable than AB2
    on the same contacts (docs/stability_map_split.csv: at a_rep = 5, where AB2's contact law is above the split's
    constant, the solid's, the split was stable at 5x AB2's limit)."""
    law = stability_law(aspect_ratio, peclet, a_rep, f_rep, brownian)
    if integrator == "split" and f_rep > 0:
        ab2_contact = law.pop("Brownian stability", 0.0)
        split = split_stability_law(aspect_ratio, peclet, brownian)
        if split and split["split Brownian stability"] >= ab2_contact:
            law.update(split)
        elif ab2_contact:
            law["Brownian stability"] = ab2_contact
    return law


def planned_dt(aspect_ratio: float, peclet: float, a_rep: float, f_rep: float, tolerance: float | None = 0.01,
               dt_max: float = 1e-2, brownian: bool = True, integrator: str = "ab2") -> PlannedStep:
    """The time step of a rigid scene without probing it: half the measured AB2 stability law and within the
    accuracy bound of suggest_dt, rounded down to one digit.

    Stability: dt < STABILITY_C_BROWNIAN / (a_rep^2 D_perp*) (Brownian steps into the repulsion range) and
    dt < STABILITY_C_SHEAR / (a_rep gamma* L) (the flow's approach, L = 2 r_p); the plan takes half the smaller.
    Accuracy: tolerance / (K a_rep^2 D_perp*) with K of suggest_dt (ACCURACY_K_BROWNIAN, or ACCURACY_K_SHEAR for
    Pe >= SHEAR_DOMINATED_PECLET). D_perp* of an isolated fiber in the scene's time unit (1/D_R below Pe = 1e-2,
    1/shear rate above: D_R* = 1/Pe there; Eq. 2.60). Without repulsion (f_rep = 0) no contact limit applies.

    ``integrator = "split"``: half the split integrator's Brownian law (split_stability_law) in place of AB2's,
    AB2's shear law kept (not measured with split), and no accuracy bound: the K above is AB2's calibration; the
    split runs were measured within 2 standard errors (3-6 %) of AB2 at its converged dt, not to 1 %
    (docs/speed_accuracy.md), so ``tolerance`` is not enforced there.
    """
    law = integrator_stability_law(aspect_ratio, peclet, a_rep, f_rep, brownian, integrator)
    if integrator == "split" and f_rep > 0:
        tolerance = None
    limits = {"cap": dt_max, **{k: 0.5 * v for k, v in law.items()}}
    low = peclet < ROTATIONAL_TIME_SCALE_BELOW_PECLET
    d_perp = isolated_perpendicular_diffusivity(aspect_ratio, peclet, brownian)
    if f_rep > 0 and d_perp > 0 and tolerance is not None:
        k = ACCURACY_K_SHEAR if (not low and peclet >= SHEAR_DOMINATED_PECLET) else ACCURACY_K_BROWNIAN
        limits["accuracy"] = tolerance / (k * a_rep * a_rep * d_perp)
    binding = min(limits, key=limits.get)
    return PlannedStep(round_down_one_digit(limits[binding]), binding, limits)


def round_down_two_digits(x: float) -> float:
    """x rounded down to two significant digits (3.94e-5 -> 3.9e-5)."""
    e = math.floor(math.log10(x)) - 1
    return float(f"{math.floor(x / 10.0**e * (1 + 1e-12)) * 10.0**e:.2g}")


def isolated_rotational_diffusivity(peclet: float) -> float:
    """D_R* of an isolated fiber in the scene's time unit: 1 for t_s = 1/D_R (at rest or Pe below
    ROTATIONAL_TIME_SCALE_BELOW_PECLET), 1/Pe for t_s = 1/shear rate (Eq. 3.6)."""
    return 1.0 if peclet < ROTATIONAL_TIME_SCALE_BELOW_PECLET else 1.0 / peclet


def courant_dt(aspect_ratio: float, peclet: float, a_rep: float, courant: float, dt_max: float) -> float:
    """The Courant-type time step of the workflow (config ``timestep.courant``): courant / (a_rep^2 r_p^2 D_R*),
    D_R* of :func:`isolated_rotational_diffusivity`, capped at ``dt_max`` and rounded down to two digits."""
    dt = courant / (a_rep * a_rep * aspect_ratio * aspect_ratio * isolated_rotational_diffusivity(peclet))
    return round_down_two_digits(min(dt, dt_max))


def dt_within_stability_law(dt: float, aspect_ratio: float, peclet: float, a_rep: float, f_rep: float,
                            integrator: str = "ab2") -> tuple[float, str]:
    """A fixed ``dt`` kept where it lies inside the measured stability law of ``integrator``
    (:func:`integrator_stability_law`), else half the binding limit rounded down to one digit: (dt, "") or
    (safe dt, the binding mechanism and its limit)."""
    limits = integrator_stability_law(aspect_ratio, peclet, a_rep, f_rep, integrator=integrator)
    if limits and dt > min(limits.values()):
        why = min(limits, key=limits.get)
        name = "AB2 " if integrator == "ab2" or why == "shear stability" else ""
        return round_down_one_digit(0.5 * limits[why]), f"the {name}{why} limit {limits[why]:.2g}"
    return dt, ""
