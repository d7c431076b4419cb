"""Fig. 3.4: <g_par>(r/D), <g_perp>(r/D) and <f(theta)> of the phases of Fig. 3.3 (averaged over the last frames)."""
from __future__ import annotations

from . import common as c


FIGURES = ('fig3_4',)


def plot(inp: c.FigureInput, args) -> None:
    pts = inp.points
    fig, axes = c.plt.subplots(1, 3, figsize=(11.5, 3.6))
    rows, psis = [], []
    for k, pt in enumerate(pts):
        name = pt.get("label") or ""
        found = c.phase_label(pt["files"]["phase"]) if "phase" in pt["files"] else ""
        lab = f"{name} $\\phi = {pt['volume_fraction']:g}$ (here: {found})".strip()
        pairs = c.open_analysis(pt["files"]["pairs"])
        hexa = c.open_analysis(pt["files"]["hexatic"])
        order = c.open_analysis(pt["files"]["order"])
        S, S_ci = c.value_ci(order, "S")
        psi, psi_ci = c.value_ci(hexa, "psi6_local")  # <|psi_j|>, as classified (analysis.phase)
        rD = pairs["r_over_D"].values
        gpar, gperp = pairs["g_par_mean"].values, pairs["g_perp_mean"].values
        theta, f = hexa["theta"].values, hexa["f_theta_mean"].values
        style = {"color": c.COLOURS[k % 8], "lw": 1.1}
        axes[0].plot(rD, gpar, label=lab, **style)
        axes[1].plot(rD, gperp, label=lab, **style)
        if k >= 2 or name in ("smectic", "solid"):
            axes[2].plot(theta, f, label=lab, **style)
            psis.append(f"{name or 'phi = ' + format(pt['volume_fraction'], 'g')} {psi:.2f}")
        for i, r in enumerate(rD):
            rows.append({"panel": "a,b", "phase_label": name, "phase_classified": found, "volume_fraction": pt["volume_fraction"], "r_over_D": float(r),
                         "g_par": float(gpar[i]), "g_perp": float(gperp[i]), "S": S, "S_ci95": S_ci, "psi6": psi, "psi6_ci95": psi_ci})
        for i, t in enumerate(theta):
            rows.append({"panel": "c", "phase_label": name, "volume_fraction": pt["volume_fraction"], "theta_deg": float(t),
                         "f_theta": float(f[i])})
    rp = pts[0]["aspect_ratio"]
    for ax, yl, ttl in ((axes[0], r"$\langle g_\parallel \rangle$", "(a)"), (axes[1], r"$\langle g_\perp \rangle$", "(b)")):
        ax.set_xlabel(r"$r/D$")
        ax.set_ylabel(yl)
        ax.set_title(ttl, loc="left", fontsize=9)
        ax.axvline(rp + 1, color="0.7", lw=0.6, ls=":")  # L/D + 1: one layer spacing
    axes[0].legend(frameon=False, fontsize=7)  # one legend for the three panels (common.layout)
    axes[2].set_xlabel(r"$\theta$ (degrees)")
    axes[2].set_ylabel(r"$\langle f(\theta) \rangle$")
    axes[2].set_title("(c)" + (r" $\langle\psi\rangle$: " + ", ".join(psis) if psis else ""), loc="left", fontsize=9)
    axes[2].set_xlim(0, 180)
    for t in (60, 120):
        axes[2].axvline(t, color="0.7", lw=0.6, ls=":")
    c.finish(fig, args, rows, inp, f"dotted: r/D = L/D + 1 = {rp + 1:g} (one layer spacing); 60 and 120 degrees (triangular lattice)", thesis="fig3_4")
