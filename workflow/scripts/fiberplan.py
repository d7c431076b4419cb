"""Plan of the workflow: which simulations, analyses and figures a config asks for (chapter 4: fiberplan_flexible).

Python without Snakemake, so that the Snakefile, the tests and the docs share one source of truth. The points,
simulations, batches and analyses are plan_model.Plan; this module holds the builders of the chapter-3 and
appendix-A figures, the registry of every builder (chapter 4 from fiberplan_flexible), the config's expansion and
cross-field checks, and :func:`build`. plan_tables.py writes the plan as the tables the rules read.

A builder returns a figure's input: ``title``, ``scale`` (one line of the runs' scale), ``options`` (the figure's
plain parameters, e.g. ``block_strain``) and ``points``: one row per plotted point with its parameters, the columns
that group it (``panel``, ``form``, ``role`` ...), its analysis files (``files``: kind -> path) and, for snapshots,
``traj``. The plot modules (fiberpipe.plots) take exactly these rows and options, as a table and arguments.
"""
from __future__ import annotations

import copy

from plan_model import (  # noqa: F401  (re-exported: the tests and plan_cost.py use fiberplan.X)
    KINDS, LOW_PECLET, Plan, Sim, cli_args, figure_input, fmt, point_spec, row, short_hash, sig,
)
from fiberplan_flexible import FIGURES as CHAPTER4_FIGURES
from fiberpipe.physics.geometry import close_packing
from fiberpipe.physics.resistance import resistance_functions
from fiberpipe.scene import fiber_volume, thermal_force_unit  # noqa: F401
from fiberpipe.sizing import volume_fraction_of_number_density



def rows(plan: Plan, points, kinds, **kw) -> list[dict]:
    return [row(plan, p, kinds, **kw) for p in points]


def fig3_2(plan: Plan, spec: dict) -> dict:
    rp = spec["aspect_ratio"]
    pts = [plan.add_point(spec, rp, phi, 0.0) for phi in spec["volume_fraction"]]
    return figure_input(f"Fig. 3.2: D_T*, D_R* vs phi (r_p = {fmt(rp)})", plan.scale_note(pts), rows(plan, pts, ["diffusion", "order"]))


def _phases(plan: Plan, spec: dict, kinds, traj: bool) -> tuple[list[dict], list[str]]:
    """The points of Figs. 3.3/3.4, each with its thesis ``label`` (``labels``, one per volume fraction)."""
    rp, labels = spec["aspect_ratio"], list(spec.get("labels") or [])
    pts = [plan.add_point(point_spec(spec, phi), rp, phi, 0.0) for phi in spec["volume_fraction"]]
    out = [row(plan, p, kinds, traj=traj, label=labels[k] if k < len(labels) else "") for k, p in enumerate(pts)]
    return out, pts


def fig3_3(plan: Plan, spec: dict) -> dict:
    out, pts = _phases(plan, spec, ["phase"], True)
    return figure_input(f"Fig. 3.3: snapshots of the four phases (r_p = {fmt(spec['aspect_ratio'])})", plan.scale_note(pts), out)


def fig3_4(plan: Plan, spec: dict) -> dict:
    out, pts = _phases(plan, spec, ["pairs", "hexatic", "order", "phase"], False)
    return figure_input(f"Fig. 3.4: g_par, g_perp, f(theta) (r_p = {fmt(spec['aspect_ratio'])})", plan.scale_note(pts), out)


def fig3_5(plan: Plan, spec: dict) -> dict:
    pts = []
    for g in spec["grid"]:
        rp = g["aspect_ratio"]
        phis = list(g.get("volume_fraction", []))
        phis += [x * close_packing(rp) for x in g.get("reduced_volume_fraction", [])]
        pts += [plan.add_point(point_spec({**spec, **g}, phi), rp, phi, 0.0) for phi in phis]
    return figure_input("Fig. 3.5: phase map phi* vs r_p", plan.scale_note(pts), rows(plan, pts, ["phase"]))


def _fig3_6_rows(plan: Plan, spec: dict, **columns) -> list[dict]:
    """The rows of Fig. 3.6: per panel (``panel``: its label, ``panel_thesis``: the thesis's (r_p, phi)) the points
    over Pe."""
    out = []
    for panel in spec["panels"]:
        pts = [plan.add_point(spec, panel["aspect_ratio"], panel["volume_fraction"], pe) for pe in spec["peclet"]]
        out += rows(plan, pts, ["stress"], panel=panel.get("label", ""), panel_thesis=panel.get("thesis", ""), **columns)
    return out


def fig3_6(plan: Plan, spec: dict) -> dict:
    out = _fig3_6_rows(plan, spec)
    return figure_input("Fig. 3.6: <S> and eta_r vs Pe", plan.scale_note([r["point"] for r in out]), out)


def fig3_6_spheroid(plan: Plan, spec: dict) -> dict:
    """The twin of Fig. 3.6: the same points with the thesis's stress model and with the spheroid's (``stress``)."""
    out = [r for form in ("thesis", "spheroid") for r in _fig3_6_rows(plan, {**spec, "stress": form}, form=form)]
    return figure_input("Fig. 3.6 twin: eta_r vs Pe, stress: thesis and stress: spheroid",
                        plan.scale_note([r["point"] for r in out]), out)


def _fig3_7_rows(plan: Plan, spec: dict, **columns) -> list[dict]:
    """The rows of Fig. 3.7: per Pe (its own ``curve``) the points over phi."""
    rp = spec["aspect_ratio"]
    return [r for pe in spec["peclet"]
            for r in rows(plan, [plan.add_point(spec, rp, phi, pe) for phi in spec["volume_fraction"]], ["stress"], **columns)]


def fig3_6_thermal(plan: Plan, spec: dict) -> dict:
    """The twin of Fig. 3.6 with the repulsion held fixed in k_B T / b (``interaction.units: thermal``) beside the
    thesis's law (fig3_6's points; column ``form``: the units). Per panel the law's f_rep, f_att at t_s = 1/D_R, where
    the two laws are the same (Pe < 1e-2 and Pe = 1: those points are fig3_6's simulations), in k_B T / b
    (fiberpipe.scene.thermal_force_unit), at the Pe of ``thermal_peclet`` (default fig3_6's)."""
    out = _fig3_6_rows(plan, spec, form="thesis")
    law = plan.interaction(spec)
    for panel in spec["panels"]:
        rp = float(panel["aspect_ratio"])
        unit = thermal_force_unit(rp, resistance_functions(rp).Y_C, 1.0)
        held = {**spec.get("interaction", {}), "units": "thermal", "f_rep": sig(float(law["f_rep"]) / unit, 9),
                "f_att": sig(float(law.get("f_att", 0.0)) / unit, 9)}
        same = lambda pe: pe < LOW_PECLET or pe == 1.0  # noqa: E731  (t_s = 1/D_R: the same law in both units)
        pes = [float(pe) for pe in spec.get("thermal_peclet", spec["peclet"])]
        pts = [plan.add_point(spec if same(pe) else {**spec, "interaction": held}, rp, panel["volume_fraction"], pe) for pe in pes]
        out += rows(plan, pts, ["stress"], panel=panel.get("label", ""), panel_thesis=panel.get("thesis", ""), form="thermal",
                    f_rep_thermal=held["f_rep"])
    return figure_input("Fig. 3.6 twin: eta_r and <S> vs Pe, interaction.units: thesis and thermal",
                        plan.scale_note([r["point"] for r in out]), out)


def fig3_7(plan: Plan, spec: dict) -> dict:
    out = _fig3_7_rows(plan, spec)
    return figure_input(f"Fig. 3.7: eta_r and <S> vs phi (r_p = {fmt(spec['aspect_ratio'])})",
                        plan.scale_note([r["point"] for r in out]), out)


def fig3_7_spheroid(plan: Plan, spec: dict) -> dict:
    """The twin of Fig. 3.7: the same points with the thesis's stress model and with the spheroid's (``stress``)."""
    out = [r for form in ("thesis", "spheroid") for r in _fig3_7_rows(plan, {**spec, "stress": form}, form=form)]
    return figure_input("Fig. 3.7 twin: eta_r vs phi, stress: thesis and stress: spheroid",
                        plan.scale_note([r["point"] for r in out]), out)


def fig3_8(plan: Plan, spec: dict) -> dict:
    p = plan.add_point(spec, spec["aspect_ratio"], spec["volume_fraction"], spec["peclet"])
    return figure_input("Fig. 3.8: transient <S> and eta_r at high Pe", plan.scale_note([p]), [row(plan, p, ["stress"], traj=True)],
                        block_strain=spec.get("block_strain", 1.0), snapshot_strains=spec.get("snapshot_strains", []))


def _nematic(plan: Plan, spec: dict):
    rp = spec["aspect_ratio"]
    rest = {phi: plan.add_point(spec, rp, phi, 0.0, init=spec.get("rest_init", "lattice"),
                                t_end=spec.get("rest_t_end")) for phi in spec["volume_fraction"]}
    shear_spec = {**spec, "duration": spec.get("shear_duration", {})}
    sheared = {(phi, pe): plan.add_point(shear_spec, rp, phi, pe, parent_point=rest[phi], frames=spec.get("shear_frames"))
               for phi in spec["volume_fraction"] for pe in spec["peclet"]}
    return rest, sheared


def fig3_9(plan: Plan, spec: dict) -> dict:
    rest, _ = _nematic(plan, spec)
    return figure_input("Fig. 3.9: nematic-at-rest suspensions", plan.scale_note(list(rest.values())),
                        rows(plan, list(rest.values()), ["order"], traj=True))


def _fig3_10_11(plan: Plan, spec: dict, which: int, fig: str) -> dict:
    _, sheared = _nematic(plan, spec)
    phi = spec["volume_fraction"][which]
    pts = [sheared[(phi, pe)] for pe in spec["peclet"]]
    return figure_input(f"Fig. {fig}: snapshots under shear, phi = {fmt(phi)}", plan.scale_note(pts),
                        rows(plan, pts, [], traj=True), snapshots=spec.get("snapshots", 5))


def fig3_10(plan, spec):
    return _fig3_10_11(plan, spec, 0, "3.10")


def fig3_11(plan, spec):
    return _fig3_10_11(plan, spec, 1, "3.11")


def fig3_12(plan: Plan, spec: dict) -> dict:
    _, sheared = _nematic(plan, spec)
    return figure_input("Fig. 3.12: transient rheology of nematic-at-rest suspensions", plan.scale_note(list(sheared.values())),
                        rows(plan, list(sheared.values()), ["stress"]), peclet=spec["peclet"],
                        volume_fraction=spec["volume_fraction"], block_strain=spec.get("block_strain"))


# ---- appendix A: the inertial model ----------------------------------------------------------------------
def _diffusion_rows(plan: Plan, points, role: str) -> list[dict]:
    """Diffusion rows (``role``: inertial or inertialess) with the number density nL^3 of each point's (rounded) phi."""
    out = rows(plan, points, ["diffusion"], role=role)
    for r in out:
        r["nL3"] = sig(r["volume_fraction"] / volume_fraction_of_number_density(r["aspect_ratio"], 1.0))
    return out


def figA_1(plan: Plan, spec: dict) -> dict:
    """Isolated (dilute) fibers at rest: the inertial model over m*, and the inertialess run of the same scene."""
    rp, spec = spec["aspect_ratio"], {"init": "random", **spec}
    phi = volume_fraction_of_number_density(rp, spec["nL3"])
    ref = plan.add_point(spec, rp, phi, 0.0)
    pts = [plan.add_point(spec, rp, phi, 0.0, mass=m) for m in spec["mass"]]
    return figure_input(f"Fig. A.1: D_T*, D_R* vs m* (r_p = {fmt(rp)}, nL^3 = {fmt(spec['nL3'])})", plan.scale_note(pts + [ref]),
                        _diffusion_rows(plan, pts, "inertial") + _diffusion_rows(plan, [ref], "inertialess"))


def figA_2(plan: Plan, spec: dict) -> dict:
    """D_T*, D_R* against nL^3, inertial (one m*) and inertialess, random starts at rest."""
    rp, m, spec = spec["aspect_ratio"], spec["mass"], {"init": "random", **spec}
    phis = [volume_fraction_of_number_density(rp, x) for x in spec["nL3"]]
    inertial = [plan.add_point(spec, rp, phi, 0.0, mass=m) for phi in phis]
    inertialess = [plan.add_point(spec, rp, phi, 0.0) for phi in phis]
    return figure_input(f"Fig. A.2: D_T*, D_R* vs nL^3, inertial (m* = {fmt(m)}) and inertialess (r_p = {fmt(rp)})",
                        plan.scale_note(inertial + inertialess),
                        _diffusion_rows(plan, inertial, "inertial") + _diffusion_rows(plan, inertialess, "inertialess"), mass=m)


FIGURES = {
    "fig3_2": fig3_2, "fig3_3": fig3_3, "fig3_4": fig3_4, "fig3_5": fig3_5, "fig3_6": fig3_6,
    "fig3_6_spheroid": fig3_6_spheroid, "fig3_6_thermal": fig3_6_thermal, "fig3_7": fig3_7,
    "fig3_7_spheroid": fig3_7_spheroid,
    "fig3_8": fig3_8, "fig3_9": fig3_9, "fig3_10": fig3_10, "fig3_11": fig3_11, "fig3_12": fig3_12,
    "figA_1": figA_1, "figA_2": figA_2, **CHAPTER4_FIGURES,
}
"""Figure id -> builder. Figs. 3.9-3.12 share one config entry, ``nematic``, Figs. 4.3-4.10 ``chapter4``
(see ``expand_config``)."""


def expand_config(config: dict) -> dict:
    """Copy the shared ``figures.nematic`` entry onto fig3_9 ... fig3_12, ``figures.phases`` onto fig3_3/3_4,
    ``figures.fig3_6`` / ``fig3_7`` onto their twins fig3_6_spheroid, fig3_6_thermal / fig3_7_spheroid and ``figures.chapter4`` onto fig4_3 ... fig4_10."""
    cfg = copy.deepcopy(config)
    figs = cfg.setdefault("figures", {})
    if "nematic" in figs:
        nem = figs.pop("nematic")
        for f in ("fig3_9", "fig3_10", "fig3_11", "fig3_12"):
            figs.setdefault(f, nem)
    if "phases" in figs:
        ph = figs.pop("phases")
        for f in ("fig3_3", "fig3_4"):
            figs.setdefault(f, ph)
    for twin in ("fig3_6", "fig3_7"):  # a twin plots its figure's points (and their spheroid twins)
        if f"{twin}_spheroid" in figs and twin in figs:
            figs[f"{twin}_spheroid"] = {**figs[twin], **figs[f"{twin}_spheroid"]}
    if "fig3_6_thermal" in figs and "fig3_6" in figs:  # the units twin plots fig3_6's points too
        figs["fig3_6_thermal"] = {**figs["fig3_6"], **figs["fig3_6_thermal"]}
    if "chapter4" in figs:
        ch4 = figs.pop("chapter4")
        for f in CHAPTER4_FIGURES:
            figs.setdefault(f, ch4)
    return cfg


def check_config(config: dict) -> None:
    """Cross-field rules the schema cannot state: strain_min <= strain_max (global and per figure) and one
    label per volume fraction. Raises ValueError naming the key."""
    entries = [("duration", config.get("duration", {}))] + [
        (f"figures.{f}.duration", spec.get("duration", {})) for f, spec in config.get("figures", {}).items()
        if isinstance(spec, dict)
    ]  # fmt: skip
    base = config.get("duration", {})
    for where, d in entries:
        d = {**base, **d}
        if "strain_min" in d and "strain_max" in d and float(d["strain_min"]) > float(d["strain_max"]):
            raise ValueError(f"{where}: strain_min = {d['strain_min']} must not exceed strain_max = {d['strain_max']}")
    for fig, spec in config.get("figures", {}).items():
        if isinstance(spec, dict) and spec.get("labels") is not None and isinstance(spec.get("volume_fraction"), list):
            if len(spec["labels"]) != len(spec["volume_fraction"]):
                raise ValueError(f"figures.{fig}.labels: {len(spec['labels'])} labels for"
                                 f" {len(spec['volume_fraction'])} volume fractions; give one label per volume fraction")


def validate_plan(plan: Plan) -> None:
    """Build and check every scene of every figure point with the simulator's own validator (fiberpipe.scene)
    and every analysis's parameters with the analysis runner's, before the first job. Raises ValueError naming
    the figure, the point and the key."""
    import warnings

    from fiberpipe.analysis.runner import parse_rest, validate
    from fiberpipe.scene import ConfigError, load_scene

    figures_of = {}
    for fig, spec in plan.figures.items():
        for r in spec["points"]:
            figures_of.setdefault(r["point"], set()).add(fig)
    for name, sim in plan.sims.items():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # allow_small_box notices: the plan warns about its own choices
            try:
                load_scene(sim.scene)
            except ConfigError as exc:
                figs = ", ".join(sorted(figures_of.get(sim.point, ()))) or "?"
                raise ValueError(f"figure {figs}, point {sim.point}: the scene is invalid: {exc}") from None
    for point, kind in sorted(plan.analyses):
        _, _, params = parse_rest(plan.analysis_args(point, kind))
        try:
            validate(kind, params)
        except ValueError as exc:
            figs = ", ".join(sorted(figures_of.get(point, ()))) or "?"
            raise ValueError(f"figure {figs}, point {point}: analysis '{kind}': {exc}") from None


def build(config: dict, results: str = "results", *, validate_scenes: bool = True) -> Plan:
    """The plan of ``config``; with ``validate_scenes`` every scene and analysis is checked (validate_plan)."""
    check_config(config)  # as the user wrote it (figures.phases), then as expanded
    cfg = expand_config(config)
    check_config(cfg)
    plan = Plan(cfg, results, FIGURES)
    if validate_scenes:
        validate_plan(plan)
    return plan
