"""Fig. 3.5: phase map phi* = phi/phi_cp (Eq. 3.25) against r_p with estimated boundaries.

(a) one symbol per simulation, by the phase label of ``fiberpipe analyze phase``; (b) the boundary estimates,
phi* midway between neighbouring states of different phase at one r_p (uncertainty: half their distance, as in
the thesis), against log10(r_p + 1).
"""
from __future__ import annotations

from collections import defaultdict
from itertools import pairwise

import numpy as np

from . import common as c

PHASES = ["isotropic", "nematic", "smectic", "solid", "unclassified"]
SYMBOL = {"isotropic": ("o", "tab:blue"), "nematic": ("s", "tab:green"), "smectic": ("^", "tab:orange"),
          "solid": ("D", "tab:red"), "unclassified": ("x", "0.5")}
SHORT = {"isotropic": "I", "nematic": "N", "smectic": "Sm", "solid": "S", "unclassified": "?"}


def _scalar(ds, name: str) -> float:
    """The averaged value the classification used (``S_avg``; older files: ``S_mean`` or a scalar ``S``)."""
    for key in (f"{name}_avg", f"{name}_mean", name):
        if key in ds and ds[key].ndim == 0:
            return float(ds[key].values)
    return float("nan")


def boundaries(states: list[tuple[float, float, str]]) -> list[dict]:
    """Transitions between neighbouring phi* at each r_p (states: (r_p, phi*, label))."""
    by_rp = defaultdict(list)
    for rp, x, lab in states:
        by_rp[rp].append((x, lab))
    out = []
    for rp, items in sorted(by_rp.items()):
        items.sort()
        for (x0, l0), (x1, l1) in pairwise(items):
            if l0 != l1 and "unclassified" not in (l0, l1):
                out.append({"aspect_ratio": rp, "transition": f"{SHORT[l0]}-{SHORT[l1]}", "phi_star": 0.5 * (x0 + x1),
                            "uncertainty": 0.5 * (x1 - x0), "log10_rp_plus_1": float(np.log10(rp + 1))})
    return out


FIGURES = ('fig3_5',)


def plot(inp: c.FigureInput, args) -> None:
    rows, states = [], []
    for pt in inp.points:
        ds = c.open_analysis(pt["files"]["phase"])
        label = str(ds["phase"].values)
        states.append((pt["aspect_ratio"], pt["reduced_volume_fraction"], label))
        rows.append({"kind": "state", "aspect_ratio": pt["aspect_ratio"], "volume_fraction": pt["volume_fraction"],
                     "phi_star": pt["reduced_volume_fraction"], "phase": label, "S": _scalar(ds, "S"),
                     "psi6": float(ds["psi6_avg"].values), "layered": int(ds["layered"].values),
                     "g_par_minimum": float(ds["g_par_minimum"].values), "init": pt["init"], "n_fibers": pt["n_fibers"]})
    bnd = boundaries(states)
    rows += [{"kind": "boundary", **b} for b in bnd]
    fig, (ax, bx) = c.plt.subplots(1, 2, figsize=(10, 4.2))
    for lab in PHASES:
        pts = [(rp, x) for rp, x, l in states if l == lab]
        if pts:
            m, col = SYMBOL[lab]
            ax.scatter(*zip(*pts), marker=m, color=col, s=42, label=lab, facecolors="none" if m != "x" else col)
    trans = defaultdict(list)
    for b in bnd:
        trans[b["transition"]].append(b)
    for k, (name, bs) in enumerate(sorted(trans.items())):
        bs.sort(key=lambda b: b["aspect_ratio"])
        ax.plot([b["aspect_ratio"] for b in bs], [b["phi_star"] for b in bs], ls=":", color="0.3", lw=1)
        c.errorbar(bx, [b["log10_rp_plus_1"] for b in bs], [b["phi_star"] for b in bs],
                   np.array([b["uncertainty"] for b in bs]), marker=c.MARKERS[k % 8], color=c.COLOURS[k % 8],
                   linestyle=":", label=name)
    ax.set_xlabel(r"$r_p$")
    ax.set_ylabel(r"$\phi^* = \phi/\phi_{cp}$")
    ax.set_ylim(0, 1)
    ax.set_title("(a) phases of the simulations; dotted: estimated boundaries", loc="left", fontsize=9)
    ax.legend(frameon=False, fontsize=8)
    bx.set_xlabel(r"$\log_{10}(r_p + 1)$")
    bx.set_ylabel(r"$\phi^*$ at the transition")
    bx.set_ylim(0, 1)
    bx.set_title("(b) boundaries (bars: half the phi* spacing)", loc="left", fontsize=9)
    if bnd:
        bx.legend(frameon=False, fontsize=8)
    c.finish(fig, args, rows, inp, thesis="fig3_5")
