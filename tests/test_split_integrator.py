"""integrator: split (engine/integrator.py, docs/simulator.md "Stiff contacts") against exact results.

* one pair pushed apart by the repulsion alone, with a fixed normal mobility (crossed fibers touching at their
  centres: no lever arm, the normal never turns), relaxes by the closed-form flow
  h(t) = h0 + log1p(a M f e^(-a h0) t)/a at any dt, even where one AB2 step is 1e5 times beyond its limit;
* the step applied is the force recorded: virial = s (displacement of the gap / (M dt));
* with no active contact the run is bitwise the AB2-flow + Euler-Maruyama run (noise: euler, integrator: ab2), so
  the free-fiber statistics of tests/test_noise_scheme.py hold unchanged;
* a pair with lever arms (the geometry turns during the step) converges at first order in dt;
* a fiber pushed by ten stiff pairs at a step 1000x the AB2 limit relaxes without overshoot (the shared mobility);
* the scene key's bad values name their key.
"""
from __future__ import annotations

import numpy as np
import pytest

from fiberpipe.backends.numpy_backend import NumpyBackend
from fiberpipe.engine.state import State
from fiberpipe.physics import forces, quaternion
from fiberpipe.scene import ConfigError, load_scene


def pair_scene(integrator="split", dt=1e-3, steps=20, **extra):
    cfg = {"aspect_ratio": 5.0, "n_fibers": 2, "box": [60.0, 60.0, 60.0], "peclet": 0.0, "brownian": False, "dt": dt,
           "t_end": steps * dt, "output": {"every": steps * dt, "series_every": 1}, "integrator": integrator, "max_overlap": 1.0}
    cfg.update(extra)
    return load_scene(cfg)


def crossed_pair(scene, h0, offset=(0.0, 0.0)):
    """Fibers along y and z, centres apart along x by 2 + h0 (closest points at the centres, normal x)."""
    pos = np.array([[[0.0, 0.0, 0.0], [2.0 + h0, offset[0], offset[1]]]])
    q = quaternion.from_axis(np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]))[None]
    return NumpyBackend(scene, State.fresh(pos, q, np.array([scene.box])))


def gaps(backend, steps):
    out = [backend._inter[0].min_gap]
    for k in range(1, steps + 1):
        backend.advance(k)
        out.append(backend._inter[0].min_gap)
    return np.array(out)


@pytest.mark.parametrize("dt, h0", [(1e-2, -0.2), (1e-5, -0.2), (1e-4, 0.05)])
def test_isolated_pair_relaxes_by_its_exact_flow(dt, h0):
    steps = 20
    sc = pair_scene(dt=dt, steps=steps)
    h = gaps(crossed_pair(sc, h0), steps)
    mobility = 2.0 / sc.resistance.Y_A  # n = x is perpendicular to both axes; no lever arm
    exact = forces.exact_gap_flow(h0, dt * np.arange(steps + 1), sc.interaction.f_rep, sc.interaction.a_rep, mobility)
    inside = exact < sc.interaction.cutoff  # beyond the cutoff the force is off and the gap stays
    assert inside[-2], "the pair left the cutoff too early: the test set-up is wrong"
    np.testing.assert_allclose(h[: np.argmin(inside) or None], exact[: np.argmin(inside) or None], rtol=0, atol=1e-12)


def test_ab2_overshoots_where_split_is_exact():
    """The same pair with integrator ab2 at dt = 1e-3: its first (Euler) step opens the gap by M dt f(h0), ~100x the
    exact flow's opening, throwing the pair far beyond the cutoff."""
    dt, h0 = 1e-3, -0.2
    sc = pair_scene(integrator="ab2", dt=dt, steps=1)
    b = crossed_pair(sc, h0)
    b.advance(1)
    x = b.state.unwrapped_position[0, :, 0]
    h = [h0, x[1] - x[0] - 2.0]
    mobility = 2.0 / sc.resistance.Y_A
    f0 = forces.normal_force_magnitude(h0, sc.interaction.f_rep, sc.interaction.a_rep)
    np.testing.assert_allclose(h[1], h0 + mobility * dt * f0, rtol=1e-12)
    exact = forces.exact_gap_flow(h0, dt, sc.interaction.f_rep, sc.interaction.a_rep, mobility)
    assert h[1] - h0 > 50.0 * (exact - h0)


def test_recorded_virial_is_the_force_the_step_applied():
    dt = 1e-3
    sc = pair_scene(dt=dt, steps=2)
    b = crossed_pair(sc, -0.1)
    h0 = b._inter[0].min_gap
    virial = b._inter[0].virial.copy()  # sum over pairs of s F_i, the force on fiber 0 (s = r_1 - r_0 = (2 + h0) x)
    b.advance(1)
    applied = (b._inter[0].min_gap - h0) / (2.0 / sc.resistance.Y_A * dt)  # force magnitude the step applied
    np.testing.assert_allclose(virial[0, 0], -(2.0 + h0) * applied, rtol=1e-12)
    assert np.count_nonzero(virial) == 1


def test_without_active_contacts_split_is_the_euler_noise_run_bitwise():
    """Brownian pair at rest, listed (1 b apart: inside the Verlet skin) but never within the cutoff."""
    steps = 30
    runs = {}
    for integrator, noise in (("split", "euler"), ("ab2", "euler")):
        sc = pair_scene(integrator=integrator, dt=1e-6, steps=steps, brownian=True, noise=noise, seed=3)
        b = crossed_pair(sc, 1.0, offset=(0.3, -0.2))
        h = gaps(b, steps)
        assert np.all(h > sc.interaction.cutoff), "a contact became active: the test set-up is wrong"
        runs[integrator] = (b.state.position.copy(), b.state.quaternion.copy())
    np.testing.assert_array_equal(runs["split"][0], runs["ab2"][0])
    np.testing.assert_array_equal(runs["split"][1], runs["ab2"][1])


def _lever_pair_state(dt, t_end):
    """A tilted pair touching off-centre (lever arms on both fibers) in shear; state at t_end."""
    steps = int(round(t_end / dt))
    sc = pair_scene(dt=dt, steps=steps, peclet=1.0)
    pos = np.array([[[0.0, 0.0, 0.0], [1.7, 2.0, -1.5]]])
    axes = np.array([[0.1, 1.0, 0.2], [0.3, 0.2, 1.0]])
    q = quaternion.from_axis(axes / np.linalg.norm(axes, axis=1, keepdims=True))[None]
    b = NumpyBackend(sc, State.fresh(pos, q, np.array([sc.box])))
    assert b._inter[0].min_gap < 0.0, "the pair does not start in contact: the test set-up is wrong"
    b.advance(steps)
    return np.concatenate([b.state.unwrapped_position[0].ravel(), b.state.orientation[0].ravel()])


def test_convergence_is_first_order_in_dt():
    """Errors against dt = t_end/640 at t_end/10, /20, /40: ratios 1.8 and 1.9 measured (-> 2, first order; the
    first steps, where the contact is stiff on the step's scale, approach it from below)."""
    t_end = 2e-3
    ref = _lever_pair_state(t_end / 640, t_end)
    errors = [np.linalg.norm(_lever_pair_state(t_end / m, t_end) - ref) for m in (10, 20, 40)]
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    assert np.all((ratios > 1.7) & (ratios < 2.3)), (errors, ratios)
    assert ratios[1] > ratios[0]


def contact_energy(backend, scene):
    """Sum over listed pairs within the cutoff of the repulsion's potential (f_rep/a_rep) e^(-a_rep h)."""
    st, vl = backend.state, backend.lists[0]
    from fiberpipe import space
    from fiberpipe.physics.geometry import segment_contact
    p = st.orientation[0]
    s = space.minimum_image(st.position[0][vl.j] - st.position[0][vl.i], st.box[0], st.le_offset[0])
    h = segment_contact(s, p[vl.i], p[vl.j], scene.half_length).gap - 2.0
    it = scene.interaction
    return float(np.sum(np.where(h < it.cutoff, it.f_rep / it.a_rep * np.exp(-it.a_rep * h), 0.0)))


def test_fiber_pressed_by_many_stiff_pairs_relaxes_without_overshoot():
    """A fiber (along y) squeezed between two rows of five crossed fibers (along z), overlapping each by 0.1 b and
    displaced by 0.03 b towards one row, at dt = 1e-3 (~1000x the AB2 limit of these contacts). Ten stiff pairs
    push it: the contact energy falls and its displacement decays without changing sign. Measured: with each pair
    at its own mobility (no sharing) the fiber swings to -0.09, 0.28, -0.48, 0.58 b and the energy rises 200-fold."""
    k, dt, steps = 5, 1e-3, 12
    sc = pair_scene(dt=dt, steps=steps, n_fibers=2 * k + 1, box=[80.0, 80.0, 80.0])
    ys = np.linspace(-4.0, 4.0, k)
    pos = [[0.03, 0.0, 0.0]] + [[1.9, y, 0.0] for y in ys] + [[-1.9, y, 0.0] for y in ys]
    axes = np.array([[0.0, 1.0, 0.0]] + [[0.0, 0.0, 1.0]] * (2 * k))
    b = NumpyBackend(sc, State.fresh(np.array([pos]), quaternion.from_axis(axes)[None], np.array([sc.box])))
    energy, x = [contact_energy(b, sc)], [b.state.position[0, 0, 0]]
    for step in range(1, steps + 1):
        b.advance(step)
        energy.append(contact_energy(b, sc))
        x.append(b.state.position[0, 0, 0])
    assert np.all(np.diff(energy) < 0.0), energy
    assert np.all(np.array(x) > 0.0) and np.all(np.diff(x) <= 0.0), x


def test_integrator_key_errors_name_their_key():
    with pytest.raises(ConfigError, match="integrator.*'ab2', 'split'"):
        pair_scene(integrator="implicit")
    with pytest.raises(ConfigError, match="'noise'.*euler"):
        pair_scene(noise="ab2")
    with pytest.raises(ConfigError, match="'integrator'.*inertial"):
        pair_scene(brownian=True, mass=0.1)
    assert pair_scene().noise == "euler" and pair_scene(noise="euler").integrator == "split"


def test_step_mean_repulsion_limits():
    h = np.array([-0.3, 0.0, 0.3])
    f = 150.0 * np.exp(-20.0 * h)
    # soft limit: f (1 - x/2), x = a M dt f
    small = forces.step_mean_repulsion(h, 150.0, 20.0, np.full(3, 0.1), 1e-12)
    np.testing.assert_allclose(small, f * (1.0 - 0.5 * 20.0 * 0.1 * 1e-12 * f), rtol=1e-12)
    # the displacement M dt F of one step is the exact flow's, for any dt
    for dt in (1e-6, 1.0, 1e6):
        opened = 0.1 * dt * forces.step_mean_repulsion(h, 150.0, 20.0, np.full(3, 0.1), dt)
        np.testing.assert_allclose(h + opened, forces.exact_gap_flow(h, dt, 150.0, 20.0, 0.1), rtol=1e-13, atol=1e-14)


@pytest.mark.slow  # ~1-2 min on the shared 2-core machine (the AB2 reference at 2e-6 and two random starts)
def test_contact_statistics_at_ten_times_the_ab2_limit_agree_with_ab2():
    """r_p = 5, phi = 0.15 at rest, the thesis's law (scene (b) of docs/speed_accuracy.md with 150 fibers), one fixed
    seed: the contact pressure P_c and the short-time D_T*, D_R* of split at dt = 1e-4 (10x AB2's limit there,
    1e-5) within 3 standard errors of AB2 at 2e-6; the largest overlap is larger (it measures the Brownian step)."""
    from fiberpipe.backends import cpu_build
    from fiberpipe.speed_accuracy import SCENES, suspension_scene

    try:
        cpu_build.load_engine()
        backend = "cpu"
    except cpu_build.EngineUnavailable:
        backend = "numpy"
    cfg = {**SCENES["diffusion"][2], "n_fibers": 150, "backend": backend}
    ref = suspension_scene(cfg, 2e-6, 0.03, 0.002)
    new = suspension_scene({**cfg, "integrator": "split"}, 1e-4, 0.03, 0.002)
    assert ref.failure is None and new.failure is None
    for name in ("P_c", "D_T_norm", "D_R_norm"):
        se = np.hypot(ref.errors[name], new.errors[name])
        assert abs(new.values[name] - ref.values[name]) < 3.0 * se, (name, new.values[name], ref.values[name], se)
    assert new.values["max_overlap"] > ref.values["max_overlap"]


def test_planned_split_step_is_half_its_measured_law_and_the_run_log_warns_beyond_it():
    from fiberpipe.engine.plan import model_plan
    from fiberpipe.step_laws import SPLIT_STABILITY_C_BROWNIAN, planned_dt, split_range_warning

    # the law's constant is the phi = 0.6 solid's measured limit (stable 5e-5, failed 1e-4 at D_perp* = 14.3)
    plan = planned_dt(5.0, 0.0, 20.0, 150.0, integrator="split")
    assert plan.binding == "split Brownian stability" and plan.dt <= 0.5 * 5e-5
    assert plan.dt >= 10 * planned_dt(5.0, 0.0, 20.0, 150.0).dt
    assert SPLIT_STABILITY_C_BROWNIAN / 14.3 < 1e-4
    base = {"aspect_ratio": 5.0, "n_fibers": 100, "volume_fraction": 0.1, "peclet": 0.0, "t_end": 1e-2, "integrator": "split"}
    assert split_range_warning(load_scene({**base, "dt": 2e-5})) is None
    beyond = load_scene({**base, "dt": 2e-4})
    assert "exceeds its measured stability limit" in split_range_warning(beyond)
    assert any(line.startswith("warning: integrator split") for line in model_plan(beyond))
    assert "outside the regimes" in split_range_warning(load_scene({**base, "dt": 1e-5, "peclet": 1000.0}))
    assert split_range_warning(load_scene({**base, "dt": 2e-4, "integrator": "ab2"})) is None


def test_a_split_scene_rebuilds_from_its_config():
    from fiberpipe.scene import build_scene

    sc = build_scene({"aspect_ratio": 5.0, "n_fibers": 100, "volume_fraction": 0.1, "dt": 1e-5, "t_end": 1e-3, "integrator": "split"})
    assert build_scene({**sc.config, "precision": "float64"}).noise == "euler"
