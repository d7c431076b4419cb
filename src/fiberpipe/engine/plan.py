"""Which terms and algorithms a scene needs, and why: printed at the start of every run (the run log)."""
from __future__ import annotations


def model_plan(scene) -> list[str]:
    """A rigid scene's modelling decisions, one line each with its reason (the flexible model's:
    engine.flexible.model_plan; fiberpipe.models picks by model)."""
    it = scene.interaction
    lines = []
    if scene.time_scale == "rotational_diffusion":
        lines.append(f"time unit: t_s = 1/D_R, because Pe = {max(scene.peclet):g} < 1e-2 (Eq. 2.60)")
    else:
        lines.append("time unit: t_s = 1/shear rate" + (" (non-Brownian)" if not scene.brownian else ", because Pe >= 1e-2"))
    if scene.n_fibers < 2:
        lines.append("pair search: skipped (a single fiber)")
    elif it.f_rep == 0 and it.f_att == 0:
        lines.append("pair search: skipped (f_rep = f_att = 0: no pair can interact)")
    else:
        lines.append(f"pair search: Lees-Edwards cell list -> Verlet list (skin {scene.skin:g} b), rebuilt on displacement;"
                     f" normal force of Eq. 2.28 for h < {it.cutoff:g} b" + (" with attraction" if it.f_att else ", repulsion only"))
        if it.units == "thermal":
            lines.append(f"repulsion units: f_rep = {it.f_rep:g} k_B T / b held fixed (interaction.units: thermal), i.e. f_rep ="
                         f" {', '.join(f'{law[0]:.4g}' for law in scene.normal_force_laws())} F_s per replica")
    if scene.brownian:
        lines.append("Brownian force and torque: on, Philox noise keyed by (seed, replica, step, fiber)"
                     f" (D_R* = {', '.join(f'{d:g}' for d in scene.rotational_diffusivities)})")
    else:
        lines.append("Brownian force and torque: off (brownian: false)")
    rates = scene.shear_rates
    if any(r > 0 for r in rates):
        lines.append(f"shear: on, Lees-Edwards boundaries (shear rate* = {', '.join(f'{r:g}' for r in rates)}), Jeffery torque")
    else:
        lines.append("shear: off (Pe = 0): no flow, no Lees-Edwards offset")
    if scene.mass > 0:
        lines.append(f"integrator: exact Ornstein-Uhlenbeck update per body axis (inertial model, m* = {scene.mass:g})")
    elif scene.integrator == "split":
        from ..step_laws import split_range_warning

        lines.append("integrator: split for stiff contacts: AB2 on the flow, Euler-Maruyama noise, each contact's repulsion"
                     " as its mean over the step of the pair's exact relaxation (docs/simulator.md, 'Stiff contacts')")
        warning = split_range_warning(scene)
        if warning:
            lines.append(warning)
    else:
        lines.append("integrator: Adams-Bashforth 2 with a forward-Euler first step (inertialess, Eqs. 2.83-2.84)")
    lines.append(f"backend: {scene.backend} ({scene.precision})")
    return lines
