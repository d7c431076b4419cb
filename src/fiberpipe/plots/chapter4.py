"""Shared helpers of the chapter-4 figure scripts (Figs. 4.3-4.10): quantities of never-dried (ND) and
dried-and-rehydrated (DR) runs against the attraction A_N, one curve per friction coefficient mu.

A figure's points (``workflow/scripts/fiberplan_flexible.py``) are the ND and DR rows (column ``protocol``: nd, dr)
of every (mu, A_N) of the grid (columns ``friction``, ``attraction``), each with its analysis files and averaging
windows (``analysis``). The estimates are block averages over each window (Sec. 4.3)
with 95 % Student-t half-widths (over seeds with several, else over blocks, ``common.value_ci``); a difference
Delta = DR - ND gets the half-width sqrt(ci_ND^2 + ci_DR^2) of two independent estimates.
"""
from __future__ import annotations

import math

import numpy as np

from . import common as c

WHICH = {"never_dried": "ND", "dried": "DR"}
PROTOCOL = {"never_dried": "nd", "dried": "dr"}
"""The ``protocol`` column of the rows of each."""


def estimate(row: dict, kind: str, name: str) -> tuple[float, float]:
    """Block-averaged ``name`` of the ``kind`` analysis of one point and its 95 % half-width."""
    return c.value_ci(c.open_analysis(row["files"][kind]), name)


def table(inp: c.FigureInput, kind: str, name: str, which=("never_dried", "dried")) -> list[dict]:
    """One row per (mu, A_N): ND and DR estimates and (with both) Delta = DR - ND."""
    rows = []
    for mu in inp.option("friction"):  # as the config gives them (the rows hold them as floats)
        points = [p for p in inp.points if p["friction"] == mu]
        by = {(p["protocol"], p["attraction"]): p for p in points}
        for a_n in [p["attraction"] for p in points if p["protocol"] == PROTOCOL["dried"]]:
            r = {"friction": mu, "attraction": a_n}
            for w in which:
                r[f"{name}_{WHICH[w]}"], r[f"{name}_{WHICH[w]}_ci95"] = estimate(by[(PROTOCOL[w], a_n)], kind, name)
            if len(which) == 2:
                r[f"delta_{name}"] = r[f"{name}_DR"] - r[f"{name}_ND"]
                r[f"delta_{name}_ci95"] = math.hypot(r[f"{name}_DR_ci95"], r[f"{name}_ND_ci95"])
            rows.append(r)
    return rows


def plot_against_attraction(ax, rows: list[dict], column: str, ylabel: str, title: str, zero_line: bool = False) -> None:
    """``column`` (and its _ci95) against A_N, one curve per mu."""
    for k, mu in enumerate(sorted({r["friction"] for r in rows})):
        sel = sorted((r for r in rows if r["friction"] == mu), key=lambda r: r["attraction"])
        c.errorbar(ax, [r["attraction"] for r in sel], [r[column] for r in sel], np.array([r[f"{column}_ci95"] for r in sel]),
                   marker=c.MARKERS[k % len(c.MARKERS)], color=c.COLOURS[k % len(c.COLOURS)], markerfacecolor="none",
                   label=rf"$\mu = {mu:g}$")  # fmt: skip
    if zero_line:
        ax.axhline(0.0, color="0.6", lw=0.6, ls=":")
    ax.set_xlabel(r"$A_N$")
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=9, loc="left")
    ax.legend(fontsize=7, frameon=False)


def nd_dr_delta_figure(inp: c.FigureInput, args, kind: str, name: str, symbol: str, note: str = "") -> None:
    """Figs. 4.4, 4.6, 4.7 (``inp.figure``): (a) ND, (b) DR, (c) Delta = DR - ND of one block-averaged quantity
    against A_N."""
    rows = table(inp, kind, name)
    fig, axes = c.plt.subplots(1, 3, figsize=(12.0, 3.8))
    plot_against_attraction(axes[0], rows, f"{name}_ND", rf"$\langle {symbol} \rangle_{{ND}}$", "(a) never dried")
    plot_against_attraction(axes[1], rows, f"{name}_DR", rf"$\langle {symbol} \rangle_{{DR}}$", "(b) dried and rehydrated")
    plot_against_attraction(axes[2], rows, f"delta_{name}", rf"$\Delta {symbol}$", "(c) DR - ND", zero_line=True)
    fig.suptitle(inp.title, fontsize=10)
    finish(fig, args, rows, inp, note, thesis=inp.figure)


def finish(fig, args, rows: list[dict], inp: c.FigureInput, note: str = "", *, thesis: str) -> None:
    """Footer with the scale, the averaging and ``note``; PNG, PDF, CSV with the comparison of figure ``thesis``."""
    delta = any(k.startswith("delta_") for r in rows for k in r)
    c.finish(fig, args, rows, inp, "bars: 95% CI (over seeds with several, else over blocks of the window)"
                                    + ("; Delta bars: sqrt(ci_ND^2 + ci_DR^2)" if delta else "") + (f"; {note}" if note else ""), thesis=thesis)  # fmt: skip
