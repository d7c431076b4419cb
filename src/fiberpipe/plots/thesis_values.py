"""What the thesis states in its text about each default figure, as data (the one source of the comparison tables).

Per figure (``ENTRIES[fig]``) a list of :class:`Entry`: the quantity, the thesis's conditions, the thesis's value or
trend (paraphrased), where in the thesis it is stated, and a rule that says how the project's value is read from
the figure's own rows (the numbers of its CSV) and how it is judged. ``plots.common.thesis_comparison`` evaluates
the rules; the figure writes the table as ``# thesis:`` lines of its CSV, and the report caption shows them
(:func:`caption`). docs/thesis_comparison.md lists the same entries with their thesis sections.

Rules (frozen dataclasses, no logic here except the figure-specific measures at the end):

- :class:`Value`: one number (``column`` of the selected rows; several rows are pooled with a Student-t interval,
  or with ``each`` every row is judged) against ``target`` (a number, or another column of the same row) with
  ``op``; agrees when the 95 % interval, widened by ``tol`` (the precision of the thesis's "about 0.8"), reaches
  the thesis value (or its side of a bound).
- :class:`Ratio`: ``column`` of two selections divided, relative errors added in quadrature.
- :class:`Trend`: ``y`` from the smallest to the largest ``x`` (per ``by`` group): increases / decreases /
  constant, resolved when the change exceeds its 95 % interval.
- :class:`Peak`: the ``x`` of the largest ``y`` lies at the thesis's ``target`` (needs three or more ``x``).
- :class:`Measure`: a function of (rows, inp) for what the rows carry only implicitly (periods, correlations).
- :class:`Words`: the thesis states no number; nothing to compare.

``requires`` (column -> thesis value) marks what the thesis's number depends on: where the selected rows differ,
the verdict is "not comparable at this scale" with the project's value still shown.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

INF = math.inf
REGION_ONE_BELOW = math.nextafter(1e-2, 0.0)
"""The largest Pe of Region I of Fig. 3.6 (Pe < 1e-2, where t_s = 1/D_R): selections are closed ranges."""


class NotComparable(Exception):
    """Raised by a measure (or the evaluation) when the rows cannot give the thesis's quantity; the message says why."""


class Missing(Exception):
    """Raised by a measure when the rows should show what the thesis states and do not (verdict: differs)."""


@dataclass(frozen=True)
class Value:
    column: str
    target: float | str
    select: dict = field(default_factory=dict)
    op: str = "="
    tol: float = 0.0
    each: bool = False
    requires: dict = field(default_factory=dict)


@dataclass(frozen=True)
class Ratio:
    column: str
    numerator: dict
    denominator: dict
    target: float
    tol_rel: float = 0.2
    requires: dict = field(default_factory=dict)


@dataclass(frozen=True)
class Trend:
    x: str
    y: str
    direction: str  # "increases", "decreases" or "constant"
    select: dict = field(default_factory=dict)
    by: str | None = None


@dataclass(frozen=True)
class Peak:
    x: str
    y: str
    target: float
    select: dict = field(default_factory=dict)
    by: str | None = None


@dataclass(frozen=True)
class Measure:
    function: Callable
    target: float
    op: str = "="
    tol: float = 0.0
    trend: bool = False  # a sign or shape (verdicts "trend agrees/differs") rather than a number
    bracket: tuple[float, float] | None = None  # the thesis's range instead of a value: agrees where they overlap
    requires: dict = field(default_factory=dict)


@dataclass(frozen=True)
class Words:
    reason: str


@dataclass(frozen=True)
class Entry:
    quantity: str
    condition: str
    thesis: str
    where: str
    rule: Value | Ratio | Trend | Peak | Measure | Words


# ---- figure-specific measures --------------------------------------------------------------------------------
def _series(rows, column, **select):
    sel = [r for r in rows if all(r.get(k) == v for k, v in select.items()) and _finite(r.get(column))]
    return sorted(sel, key=lambda r: r["strain"])


def _finite(v) -> bool:
    try:
        return math.isfinite(float(v))
    except (TypeError, ValueError):
        return False


def _period(strain: np.ndarray, y: np.ndarray) -> float:
    """The oscillation period of ``y(strain)``: the lag of the first maximum of its autocorrelation after the first
    zero crossing (uniform blocks). Raises NotComparable when the series has no such maximum."""
    y = y - y.mean()
    n = len(y)
    if n < 6 or not np.any(y):
        raise NotComparable(f"{n} blocks: too few for a period")
    acf = np.array([np.dot(y[: n - k], y[k:]) / np.dot(y, y) for k in range(n // 2 + n // 4)])
    below = np.flatnonzero(acf < 0)
    if below.size == 0:
        raise NotComparable("no zero crossing of the autocorrelation within the run: no oscillation resolved")
    lag = below[0] + int(np.argmax(acf[below[0]:]))
    if lag >= len(acf) - 1 or acf[lag] <= 0:
        raise NotComparable("no second maximum of the autocorrelation within the run")
    return float(lag * (strain[1] - strain[0]))


def oscillation_period(rows, inp):
    """the period of <S>(strain) of Fig. 3.8(a) from its autocorrelation, +- one block of strain"""
    s = _series(rows, "S", panel="(a)")
    g = np.array([r["strain"] for r in s])
    return _period(g, np.array([r["S"] for r in s])), float(g[1] - g[0]), "from the autocorrelation of <S>(strain)"


def period_over_jeffery(rows, inp):
    """the period of Fig. 3.8(a) over the Jeffery period 2 pi (r_e + 1/r_e) at the run's r_p (r_e = 0.7 r_p)"""
    from ..physics.resistance import resistance_functions

    T, dT, _ = oscillation_period(rows, inp)
    rp = inp.points[0]["aspect_ratio"]
    J = resistance_functions(rp).jeffery_period
    return T / J, dT / J, f"period {T:g} / Jeffery period {J:.3g} at r_p = {rp:g}"


def jeffery_period_rp14(rows, inp):
    """the project's Jeffery period (physics.resistance) at the thesis's r_p = 14 (a formula: no interval)"""
    from ..physics.resistance import resistance_functions

    return resistance_functions(14.0).jeffery_period, float("nan"), "physics.resistance at r_p = 14"


def anticorrelation(rows, inp):
    """the Pearson correlation of <S> and eta_r over the blocks of Fig. 3.8(a), 95 % interval from Fisher's z"""
    s = _series(rows, "S", panel="(a)")
    x, y = np.array([r["S"] for r in s]), np.array([r["eta_r"] for r in s], dtype=float)
    if len(x) < 5:
        raise NotComparable(f"{len(x)} blocks")
    rho = float(np.corrcoef(x, y)[0, 1])
    z, half = math.atanh(float(np.clip(rho, -0.999999, 0.999999))), 1.96 / math.sqrt(len(x) - 3)
    reach = max(math.tanh(z + half) - rho, rho - math.tanh(z - half))  # the wider side of the asymmetric interval
    return rho, reach, f"correlation of {len(x)} blocks"


def isotropic_S_floor(n: int, samples: int = 400) -> float:
    """Mean <S> (largest eigenvalue of Q) of ``n`` independent random axes: the finite-N floor of an isotropic S."""
    from ..physics.order import nematic_order

    rng = np.random.default_rng(0)
    p = rng.normal(size=(samples, n, 3))
    p /= np.linalg.norm(p, axis=-1, keepdims=True)
    return float(np.mean([nematic_order(q) for q in p]))


def isotropic_S(rows, inp):
    """<S> of the isotropic panel (not comparable below the finite-N floor of random axes)

    Not comparable where the thesis's 0.015 lies below the mean <S> of N random axes at the run's N by more than
    the interval (the thesis: N >= 3610)."""
    iso = [r for r in rows if r.get("phase_label") == "isotropic" and _finite(r.get("S"))]
    if not iso:
        raise NotComparable("no isotropic panel")
    n = next((p["n_fibers"] for p in (inp.points if inp else []) if p.get("volume_fraction") == iso[0]["volume_fraction"]), None)
    S, ci = float(iso[0]["S"]), float(iso[0].get("S_ci95", float("nan")))
    if n and isotropic_S_floor(int(n)) > 0.015 + (ci if math.isfinite(ci) else 0.0):
        raise NotComparable(f"<S> = {S:.3g} +- {ci:.2g}; N = {n} random axes already give <S> ~ "
                            f"{isotropic_S_floor(int(n)):.2g} > 0.015 (thesis N >= 3610)")
    return S, ci, ""


def boundary(transition: str, lo_phi: float, hi_phi: float, aspect_ratio: float = 5.0) -> Measure:
    """The phi* of ``transition`` at ``aspect_ratio`` (Fig. 3.5 boundary rows) against the thesis's bracket
    phi in [lo_phi, hi_phi] (the phases of Fig. 3.3), converted to phi* = phi / phi_cp (Eq. 3.25)."""
    from ..physics.geometry import close_packing

    cp = close_packing(aspect_ratio)

    def measure(rows, inp):
        """the phi* (+- half the spacing) of the boundary rows"""
        states = [r for r in rows if r.get("kind") == "state" and r.get("aspect_ratio") == aspect_ratio]
        if not states:
            raise NotComparable(f"no runs at r_p = {aspect_ratio:g}")
        found = [r for r in rows if r.get("kind") == "boundary" and r.get("aspect_ratio") == aspect_ratio
                 and r.get("transition") == transition]
        if not found:
            raise Missing(f"no {transition} boundary at r_p = {aspect_ratio:g} (phases: "
                             + ", ".join(f"{r['volume_fraction']:g} {r['phase']}" for r in states) + ")")
        b = found[0]
        return b["phi_star"], b["uncertainty"], ""

    return Measure(measure, float("nan"), bracket=(lo_phi / cp, hi_phi / cp))


def classified(label: str):
    """A measure: 1 when the Fig. 3.3 panel the thesis calls ``label`` is classified so here, else 0."""
    def measure(rows, inp):
        """1 where the panel is classified as the thesis labels it (analysis.phase), else 0"""
        r = next((r for r in rows if r.get("phase_label") == label), None)
        if r is None:
            raise NotComparable(f"no {label} panel")
        return float(r.get("phase_classified") == label), float("nan"), f"classified here: {r.get('phase_classified')}"

    return measure


def strain_at_least(required: float, then: Callable):
    """A measure that is not comparable when the runs' strain is shorter than ``required``."""
    def measure(rows, inp):
        """not comparable below the strain the thesis's quantity needs"""
        reach = max((float(r["strain"]) for r in rows if _finite(r.get("strain"))), default=0.0)
        if reach < required:
            raise NotComparable(f"the runs reach strain {reach:.3g} < {required:g}")
        return then(rows, inp)

    return measure


def models_equivalent(column: str):
    """A measure for Fig. A.2: the largest |inertial - inertialess| over nL^3 in units of its 95 % interval."""
    def measure(rows, inp):
        """the largest abs(inertial - inertialess) over nL^3 in units of its 95 % half-width"""
        by = {(r["model"], r["nL3"]): r for r in rows}
        z = []
        for (model, nl3), r in by.items():
            o = by.get(("inertialess", nl3))
            if model == "inertial" and o is not None:
                ci = math.hypot(r[column + "_ci95"], o[column + "_ci95"])
                z.append(abs(r[column] - o[column]) / ci if ci > 0 else INF)
        if not z:
            raise NotComparable("no nL^3 with both models")
        return max(z), float("nan"), f"largest over {len(z)} nL^3 of abs(difference) / its 95 % half-width"

    return measure


# ---- the entries ---------------------------------------------------------------------------------------------
S_ISO = "isotropic: <S> <= 0.22 (Sec. 3.3.2)"
_MU5 = {"friction": (5, INF)}
_MU10 = {"friction": (10, INF)}

ENTRIES: dict[str, list[Entry]] = {
    "fig3_2": [
        Entry("D_T*", "smallest phi, r_p = 5", "about 1", "Sec. 3.3.1, on Fig. 3.2",
              Value("D_T_star", 1.0, {"volume_fraction": "min"}, tol=0.1)),
        Entry("D_R*", "smallest phi, r_p = 5", "about 1", "Sec. 3.3.1, on Fig. 3.2",
              Value("D_R_star", 1.0, {"volume_fraction": "min"}, tol=0.1)),
        Entry("D_T*", "r_p = 5, phi up to 0.4", "decreases with phi towards 0", "Sec. 3.3.1, on Fig. 3.2",
              Trend("volume_fraction", "D_T_star", "decreases")),
        Entry("D_R*", "r_p = 5, isotropic runs", "decreases with phi towards 0", "Sec. 3.3.1, on Fig. 3.2",
              Trend("volume_fraction", "D_R_star", "decreases", {"D_R_star_valid": 1})),
        Entry("<S>", "r_p = 5, every phi of the figure", "isotropic (<S> <= 0.22)", "Sec. 3.3.1, on Fig. 3.2",
              Value("S", 0.22, op="<=", each=True)),
    ],
    "fig3_3": [
        Entry("phase", f"r_p = 5, phi = {phi:g}", label, "Sec. 3.3.2, Fig. 3.3 caption",
              Measure(classified(label), 1.0, tol=0.0))
        for phi, label in ((0.15, "isotropic"), (0.45, "nematic"), (0.52, "smectic"), (0.70, "solid"))
    ],
    "fig3_4": [
        Entry("<S> isotropic", "r_p = 5, phi = 0.15", "0.015", "Sec. 3.3.2, on Fig. 3.3",
              Measure(isotropic_S, 0.015, tol=0.01)),
        *(Entry(f"<S> {label}", "r_p = 5", ">= 0.75", "Sec. 3.3.2, on Fig. 3.3",
                Value("S", 0.75, {"phase_label": label, "panel": "a,b"}, op=">="))
          for label in ("nematic", "smectic", "solid")),
        Entry("<psi> smectic", "r_p = 5, phi = 0.52", "0.37", "Sec. 3.3.2, on Fig. 3.4c",
              Value("psi6", 0.37, {"phase_label": "smectic", "panel": "a,b"}, tol=0.03)),
        Entry("<psi> solid", "r_p = 5, phi = 0.70", "0.79", "Sec. 3.3.2, on Fig. 3.4c",
              Value("psi6", 0.79, {"phase_label": "solid", "panel": "a,b"}, tol=0.03)),
    ],
    "fig3_5": [
        Entry("I-N boundary phi*", "r_p = 5", f"between the isotropic phi = 0.15 and the nematic 0.45",
              "Sec. 3.3.2, Fig. 3.3 caption", boundary("I-N", 0.15, 0.45)),
        Entry("N-Sm boundary phi*", "r_p = 5", "between the nematic phi = 0.45 and the smectic 0.52",
              "Sec. 3.3.2, Fig. 3.3 caption", boundary("N-Sm", 0.45, 0.52)),
        Entry("Sm-S boundary phi*", "r_p = 5", "between the smectic phi = 0.52 and the solid 0.70",
              "Sec. 3.3.2, Fig. 3.3 caption", boundary("Sm-S", 0.52, 0.70)),
        Entry("I-N boundary phi*", "against r_p", "decreases as r_p grows", "Sec. 3.3.2, on Fig. 3.5b",
              Trend("aspect_ratio", "phi_star", "decreases", {"kind": "boundary", "transition": "I-N"})),
        Entry("N-Sm boundary phi*", "log10(r_p + 1) >= 1", "increases with r_p", "Sec. 3.3.2, on Fig. 3.5b",
              Trend("aspect_ratio", "phi_star", "increases", {"kind": "boundary", "transition": "N-Sm",
                                                               "aspect_ratio": (9, INF)})),
    ],
    "fig3_6": [
        Entry("eta_r", "both panels, Region I (Pe < 1e-2)", "shear thinning", "Sec. 3.3.3, on Fig. 3.6",
              Trend("peclet", "eta_r", "decreases", {"peclet": (0, REGION_ONE_BELOW)}, by="panel")),
        Entry("eta_r", "both panels, Region III (Pe >= 1e2)", "shear thinning towards a plateau",
              "Sec. 3.3.3, on Fig. 3.6", Trend("peclet", "eta_r", "decreases", {"peclet": (100, INF)}, by="panel")),
        Entry("<S>", "both panels, smallest Pe", "zero (isotropic)", "Sec. 3.3.3, on Fig. 3.6",
              Value("S", 0.22, {"peclet": "min"}, op="<=", each=True)),
        Entry("<S>", "both panels", "increases with Pe", "Sec. 3.3.3, on Fig. 3.6",
              Trend("peclet", "S", "increases", by="panel")),
        Entry("<S>", "(a) r_p = 50, phi = 0.031, largest Pe", "plateau about 0.9", "Sec. 3.3.3, on Fig. 3.6a",
              Value("S", 0.9, {"panel": "(a)", "peclet": "max"}, tol=0.05, requires={"aspect_ratio": 50})),
        Entry("<S>(a) - <S>(b)", "1 <= Pe <= 1e5", "larger for the longer fibers (a)", "Sec. 3.3.3, on Fig. 3.6",
              Trend("aspect_ratio", "S", "increases", {"peclet": (1, 1e5)}, by="peclet")),
    ],
    "fig3_7": [
        Entry("eta_r", "phi = 3e-4, every Pe", "about 1", "Sec. 3.3.3, on Fig. 3.7",
              Value("eta_r", 1.0, {"volume_fraction": 3e-4}, tol=0.05, each=True)),
        Entry("eta_r", "every Pe", "increases with phi", "Sec. 3.3.3, on Fig. 3.7",
              Trend("volume_fraction", "eta_r", "increases", by="peclet")),
        Entry("<S>", "every Pe", "increases with phi", "Sec. 3.3.3, on Fig. 3.7",
              Trend("volume_fraction", "S", "increases", by="peclet")),
        Entry("eta_r(Pe = 1) / eta_r(Pe = 100)", "r_p = 14, phi = 0.093", "5", "Sec. 3.3.3, on Fig. 3.7",
              Ratio("eta_r", {"peclet": 1, "volume_fraction": 0.093}, {"peclet": 100, "volume_fraction": 0.093}, 5.0,
                    requires={"aspect_ratio": 14})),
        Entry("<S>(Pe = 100) / <S>(Pe = 1)", "r_p = 14, phi = 3e-4", "about 10", "Sec. 3.3.3, on Fig. 3.7",
              Ratio("S", {"peclet": 100, "volume_fraction": 3e-4}, {"peclet": 1, "volume_fraction": 3e-4}, 10.0,
                    requires={"aspect_ratio": 14})),
        Entry("<S>(Pe = 100) / <S>(Pe = 1)", "r_p = 14, phi = 0.093", "about 4", "Sec. 3.3.3, on Fig. 3.7",
              Ratio("S", {"peclet": 100, "volume_fraction": 0.093}, {"peclet": 1, "volume_fraction": 0.093}, 4.0,
                    requires={"aspect_ratio": 14})),
    ],
    "fig3_8": [
        Entry("Jeffery period (strain)", "r_p = 14 (r_e = 0.7 r_p)", "62", "Sec. 3.3.4",
              Measure(jeffery_period_rp14, 62.0, tol=0.5)),
        Entry("oscillation period / Jeffery period", "Pe = 1e5, phi = 0.044", "40 / 62: a little over one half",
              "Sec. 3.3.4, on Fig. 3.8a", Measure(period_over_jeffery, 40.0 / 62.0, tol=3.0 / 62.0)),  # "40": +- 3
        Entry("oscillation period (strain)", "r_p = 14, Pe = 1e5", "about 40", "Sec. 3.3.4, on Fig. 3.8a",
              Measure(oscillation_period, 40.0, tol=5.0, requires={"aspect_ratio": 14})),
        Entry("correlation of <S> and eta_r", "Pe = 1e5", "anti-correlated oscillations", "Sec. 3.3.4, on Fig. 3.8a",
              Measure(anticorrelation, 0.0, op="<", trend=True)),
    ],
    "fig3_9": [
        Entry("<S> at rest", "both phi (thesis r_p = 10, phi = 0.30 and 0.46)", "nematic (<S> >= 0.48)",
              "Sec. 3.3.5, on Fig. 3.9", Value("S", 0.48, op=">=", each=True)),
        Entry("phi*", "r_p = 10, phi = 0.30 (near I-N)", "0.34", "Sec. 3.3.5, Fig. 3.9 caption",
              Value("phi_star", 0.34, {"volume_fraction": "min"}, tol=0.03)),
        Entry("phi*", "r_p = 10, phi = 0.46 (near N-Sm)", "0.51", "Sec. 3.3.5, Fig. 3.9 caption",
              Value("phi_star", 0.51, {"volume_fraction": "max"}, tol=0.03)),
    ],
    "fig3_10": [
        Entry("<S> of the frames", "phi = 0.30, Pe = 0.1", "about 0.75 throughout", "Sec. 3.3.5, on Fig. 3.12a",
              Value("S_frame", 0.75, {"peclet": 0.1}, tol=0.05)),
        Entry("<S> of the frames", "phi = 0.30, Pe = 10", "about 0.8 throughout", "Sec. 3.3.5, on Fig. 3.12c",
              Value("S_frame", 0.8, {"peclet": 10}, tol=0.05)),
    ],
    "fig3_11": [
        Entry("<S> of the frames", f"phi = 0.46, Pe = {pe:g}", "about 0.95", "Sec. 3.3.5, on Fig. 3.12a,b",
              Value("S_frame", 0.95, {"peclet": pe}, tol=0.05)) for pe in (0.1, 1.0)
    ],
    "fig3_12": [
        Entry("<S>", "phi = 0.30, Pe = 0.1", "about 0.75 throughout", "Sec. 3.3.5, on Fig. 3.12a",
              Value("S", 0.75, {"peclet": 0.1, "volume_fraction": "min"}, tol=0.05)),
        Entry("<S>", "phi = 0.30, Pe = 10", "about 0.8 throughout", "Sec. 3.3.5, on Fig. 3.12c",
              Value("S", 0.8, {"peclet": 10, "volume_fraction": "min"}, tol=0.05)),
        Entry("<S>", "phi = 0.46, Pe = 1", "about 0.95", "Sec. 3.3.5, on Fig. 3.12b",
              Value("S", 0.95, {"peclet": 1, "volume_fraction": "max"}, tol=0.05)),
        Entry("<N2>/(eta0 D_R)", "phi = 0.30, Pe = 10", "fluctuates around 0", "Sec. 3.3.5, on Fig. 3.12c",
              Value("N2_per_DR", 0.0, {"peclet": 10, "volume_fraction": "min"}, tol=0.0)),
        Entry("<N1>/(eta0 D_R)", "phi = 0.30, Pe = 10", "fluctuates around a positive value",
              "Sec. 3.3.5, on Fig. 3.12c", Value("N1_per_DR", 0.0, {"peclet": 10, "volume_fraction": "min"}, op=">")),
        Entry("period of <S> (strain)", "phi = 0.46, Pe = 10", "about 280", "Sec. 3.3.5, on Fig. 3.12c",
              Measure(strain_at_least(560, lambda rows, inp: (float("nan"), float("nan"), "")), 280.0)),
    ],
    "fig4_3": [
        Entry("mean Delta eta_r over t4 < t* <= t5", "mu = 15", "decreases as A_N grows", "Sec. 4.4, on Fig. 4.3",
              Trend("attraction", "delta_eta_r", "decreases")),
    ],
    "fig4_4": [
        Entry("eta_r,ND", "A_N = 0", "increases with mu", "Sec. 4.4, on Fig. 4.4a",
              Trend("friction", "eta_r_ND", "increases", {"attraction": 0})),
        Entry("eta_r,DR", "A_N = 0", "increases with mu", "Sec. 4.4, on Fig. 4.4b",
              Trend("friction", "eta_r_DR", "increases", {"attraction": 0})),
        Entry("eta_r,ND", "mu = 0, A_N = 0", "near 1", "Sec. 4.4, on Fig. 4.4a",
              Value("eta_r_ND", 1.0, {"friction": 0, "attraction": 0}, tol=0.1)),
        Entry("eta_r,ND", "mu >= 5", "increases with A_N (0 to 20, then a plateau)", "Sec. 4.4, on Fig. 4.4a",
              Trend("attraction", "eta_r_ND", "increases", _MU5, by="friction")),
        Entry("Delta eta_r", "mu = 0, every A_N", "about 0", "Sec. 4.4, on Fig. 4.4c",
              Value("delta_eta_r", 0.0, {"friction": 0}, tol=0.05, each=True)),
        Entry("Delta eta_r", "A_N = 0, mu > 0", "positive", "Sec. 4.4, on Fig. 4.4c",
              Value("delta_eta_r", 0.0, {"attraction": 0, "friction": (1e-9, INF)}, op=">", each=True)),
        Entry("Delta eta_r", "mu >= 5", "decreases with A_N", "Sec. 4.4, on Fig. 4.4c",
              Trend("attraction", "delta_eta_r", "decreases", _MU5, by="friction")),
        Entry("Delta eta_r", "mu >= 5, largest A_N", "negative", "Sec. 4.4, on Fig. 4.4c",
              Value("delta_eta_r", 0.0, {**_MU5, "attraction": "max"}, op="<", each=True)),
    ],
    "fig4_5": [
        Entry("snapshots", "(mu, A_N) = (0, 0), (0, 50), (15, 0), (15, 50)",
              "uniform at (0, 0); flocs and voids at A_N = 50; a persistent network at (15, 50)", "Sec. 4.4, on Fig. 4.5",
              Words("the thesis describes the snapshots in words only (Figs. 4.7-4.9 measure the structure)")),
    ],
    "fig4_6": [
        *(Entry(f"E_elas,{w}", "mu = 0, every A_N", "0", "Sec. 4.4, on Fig. 4.6",
                Value(f"elastic_energy_{w}", 0.0, {"friction": 0}, tol=1e-3, each=True)) for w in ("ND", "DR")),
        Entry("E_elas,ND", "mu >= 5", "increases with A_N", "Sec. 4.4, on Fig. 4.6a",
              Trend("attraction", "elastic_energy_ND", "increases", _MU5, by="friction")),
        Entry("E_elas,DR", "mu >= 5", "maximum at A_N about 30", "Sec. 4.4, on Fig. 4.6b",
              Peak("attraction", "elastic_energy_DR", 30.0, _MU5, by="friction")),
        Entry("Delta E_elas", "mu >= 5, every A_N", "positive", "Sec. 4.4, on Fig. 4.6c",
              Value("delta_elastic_energy", 0.0, _MU5, op=">", each=True)),
        Entry("Delta E_elas", "mu >= 5", "maximum at A_N about 20", "Sec. 4.4, on Fig. 4.6c",
              Peak("attraction", "delta_elastic_energy", 20.0, _MU5, by="friction")),
    ],
    "fig4_7": [
        Entry("<I> ND", "every A_N", "increases with mu", "Sec. 4.4, on Fig. 4.7",
              Trend("friction", "intensity_ND", "increases", by="attraction")),
        Entry("<I> ND", "every mu", "increases with A_N", "Sec. 4.4, on Fig. 4.7",
              Trend("attraction", "intensity_ND", "increases", by="friction")),
        Entry("Delta I", "every mu and A_N", "positive", "Sec. 4.4, on Fig. 4.7c",
              Value("delta_intensity", 0.0, op=">", each=True)),
        Entry("Delta I", "every A_N", "increases with mu", "Sec. 4.4, on Fig. 4.7c",
              Trend("friction", "delta_intensity", "increases", by="attraction")),
        Entry("Delta I", "every mu", "insensitive to A_N", "Sec. 4.4, on Fig. 4.7c",
              Trend("attraction", "delta_intensity", "constant", by="friction")),
    ],
    "fig4_8": [
        Entry("<S_ND>/N_fib", "mu <= 5", "increases with A_N", "Sec. 4.4, on Fig. 4.8a",
              Trend("attraction", "largest_fraction_ND", "increases", {"friction": (0, 5)}, by="friction")),
        Entry("<S_ND>/N_fib", "mu >= 10", "about 0.5", "Sec. 4.4, on Fig. 4.8a",
              Value("largest_fraction_ND", 0.5, _MU10, tol=0.1, each=True)),
        Entry("<S_DR>/N_fib", "mu >= 5, A_N >= 20", "about 1", "Sec. 4.4, on Fig. 4.8b",
              Value("largest_fraction_DR", 1.0, {**_MU5, "attraction": (20, INF)}, tol=0.05, each=True)),
    ],
    "fig4_9": [
        Entry("<V_DR>/L_box^3", "every mu", "decreases as A_N grows", "Sec. 4.4, on Fig. 4.9b",
              Trend("attraction", "volume_major_DR", "decreases", by="friction")),
        Entry("<R_g,DR>/L_box", "A_N >= 30", "larger for mu = 0 than for mu >= 5", "Sec. 4.4, on Fig. 4.9a",
              Trend("friction", "rg_major_DR", "decreases", {"attraction": (30, INF)}, by="attraction")),
    ],
    "fig4_10": [
        Entry("<h_DR>", "every mu", "decreases as A_N grows", "Sec. 4.4, on Fig. 4.10a",
              Trend("attraction", "mean_h_DR", "decreases", by="friction")),
        Entry("<h_DR> - h_eq", "mu = 0, A_N > 0", "near the equilibrium separation", "Sec. 4.4, on Fig. 4.10a",
              Value("mean_h_DR", "h_eq", {"friction": 0, "attraction": (1e-9, INF)}, tol=0.02, each=True)),
        Entry("<h_DR> - h_eq", "A_N = 50, every mu", "indistinguishable from 0", "Sec. 4.4, on Fig. 4.10a",
              Value("mean_h_DR", "h_eq", {"attraction": 50}, tol=0.02, each=True)),
        Entry("Delta h", "mu = 10 and 15, A_N >= 9", "positive", "Sec. 4.4, on Fig. 4.10b",
              Value("delta_mean_h", 0.0, {**_MU10, "attraction": (9, INF)}, op=">", each=True)),
    ],
    "figA_1": [
        Entry("D_R*", "1e-6 <= m* <= 1e-2", "fluctuates around 1", "App. A.3, on Fig. A.1",
              Value("D_R_star", 1.0, {"mass": (1e-6, 1e-2)}, tol=0.05, each=True)),
        Entry("D_T*", "m* <= 1e-2", "inertia has no impact (the inertialess value, 1)", "App. A.3",
              Value("D_T_star", 1.0, {"mass": (1e-6, 1e-2)}, tol=0.05, each=True)),
        Entry("D_R*", "m* above 1e-2", "decreases to small non-zero values", "App. A.3, on Fig. A.1",
              Trend("mass", "D_R_star", "decreases", {"mass": (1e-2, INF)})),
        Entry("D_T*(m* = 100) / D_T*(m* = 10)", "nL^3 = 0.27", "0.7 (a 30 % drop)", "App. A.3, on Fig. A.1",
              Ratio("D_T_star", {"mass": 100.0}, {"mass": 10.0}, 0.7, tol_rel=0.15)),
    ],
    "figA_2": [
        Entry("D_T*", "both models", "decreases as nL^3 grows", "App. A.3, on Fig. A.2",
              Trend("nL3", "D_T_star", "decreases", by="model")),
        Entry("D_R*", "both models", "decreases as nL^3 grows", "App. A.3, on Fig. A.2",
              Trend("nL3", "D_R_star", "decreases", by="model")),
        Entry("D_T*: inertial vs inertialess", "every nL^3", "equivalent", "App. A.3, on Fig. A.2",
              Measure(models_equivalent("D_T_star"), 1.0, op="<=")),
        Entry("D_R*: inertial vs inertialess", "every nL^3", "equivalent", "App. A.3, on Fig. A.2",
              Measure(models_equivalent("D_R_star"), 1.0, op="<=")),
    ],
}


# ---- the report caption --------------------------------------------------------------------------------------
HEADER = "# thesis: "
"""The prefix of the comparison lines in a figure's CSV."""


class Caption:
    """The comparison table of one figure for its report caption (``{{ snakemake.params.thesis.text(path) }}``):
    the ``# thesis:`` lines of the figure's CSV where it exists, else the thesis's statements alone. Its repr is
    fixed, so that Snakemake does not see a changed parameter."""

    def __init__(self, figure: str):
        self.figure = figure

    def __repr__(self) -> str:
        return f"Caption({self.figure!r})"

    def text(self, csv_path: str | None = None) -> str:
        return caption(self.figure, csv_path)


def caption(figure: str, csv_path: str | None = None) -> str:
    """An rst bullet list: per entry, the thesis's statement and (where the figure's CSV has been written) the
    project's value and the verdict."""
    if figure not in ENTRIES:
        return "- the thesis states no values for this figure"
    lines = []
    if csv_path and Path(csv_path).exists():
        lines = [ln[len(HEADER):].strip() for ln in Path(csv_path).read_text().splitlines() if ln.startswith(HEADER)]
        lines = [ln for ln in lines if not ln.startswith("quantity |")]
    if not lines:
        lines = [f"{e.quantity} | {e.condition} | thesis: {e.thesis} ({e.where}) | here: not yet computed"
                 for e in ENTRIES[figure]]
    return "\n".join(f"- {ln}" for ln in lines)


# ---- the table of docs/thesis_comparison.md ------------------------------------------------------------------
def describe_selection(select: dict) -> str:
    """A selection as text: ``peclet 100..inf``, ``panel = (a)``; a closed range's upper bound just below a round
    number (REGION_ONE_BELOW) reads as ``peclet 0..<0.01``."""
    def bound(x: float) -> str:
        shown = float(f"{x:g}")
        return f"<{shown:g}" if x < shown else f"{x:g}"
    return ", ".join(f"{k} {v[0]:g}..{bound(v[1])}" if isinstance(v, tuple) else f"{k} = {v}" for k, v in select.items())


def _where(select: dict) -> str:
    text = describe_selection(select)
    return f" at {text}" if text else ""


def describe(rule) -> str:
    """How the project's value is read from the figure's rows and judged, in words."""
    ops = {"=": "", "<=": "<= ", ">=": ">= ", "<": "< ", ">": "> "}
    if isinstance(rule, Value):
        what = "each row's" if rule.each else "the"
        tol = f" widened by {rule.tol:g}" if rule.tol else ""
        need = f"; needs {_where(rule.requires)[4:]}" if rule.requires else ""
        return f"{what} `{rule.column}`{_where(rule.select)} vs {ops[rule.op]}{rule.target} (95 % interval{tol}){need}"
    if isinstance(rule, Ratio):
        need = f"; needs {_where(rule.requires)[4:]}" if rule.requires else ""
        return (f"`{rule.column}`{_where(rule.numerator)} / `{rule.column}`{_where(rule.denominator)} vs {rule.target:g} "
                f"(interval widened by {100 * rule.tol_rel:g} %){need}")
    if isinstance(rule, Trend):
        by = f" per `{rule.by}`" if rule.by else ""
        return f"`{rule.y}` from the smallest to the largest `{rule.x}`{_where(rule.select)}{by}: {rule.direction} beyond its 95 % interval"
    if isinstance(rule, Peak):
        by = f" per `{rule.by}`" if rule.by else ""
        return f"`{rule.x}` of the largest `{rule.y}`{_where(rule.select)}{by} vs {rule.target:g} (3+ values of `{rule.x}`)"
    if isinstance(rule, Measure):
        doc = (rule.function.__doc__ or rule.function.__qualname__).strip().split("\n")[0]
        if rule.bracket is not None:
            return f"{doc} phi* vs the bracket {rule.bracket[0]:.3g}..{rule.bracket[1]:.3g} (overlap)"
        return f"{doc} vs {ops[rule.op]}{rule.target:.3g}" + (f" (interval widened by {rule.tol:.2g})" if rule.tol else "")
    return rule.reason


def markdown() -> str:
    """The entries as one markdown table per figure (docs/thesis_comparison.md holds this text)."""
    out = []
    for figure, entries in ENTRIES.items():
        out += [f"### {figure}", "", "| quantity | condition | thesis | where stated | the project's value, judged |",
                "|---|---|---|---|---|"]
        out += [f"| {e.quantity} | {e.condition} | {e.thesis} | {e.where} | {describe(e.rule)} |".replace("<", "&lt;")
                for e in entries]
        out.append("")
    return "\n".join(out)
