"""Dynamics of linked fibers: equilibrium shape at rest, relaxation, closed joints in shear, Jeffery orbits,
static friction and Coulomb breaking, the attractive equilibrium separation of Eq. 4.4."""
import dataclasses
import math

import numpy as np
import pytest

from fiberpipe import space
from fiberpipe.backends.numpy_flexible import NumpyFlexibleBackend
from fiberpipe.engine.flexible import FlexibleState
from fiberpipe.physics import flexible as fx
from fiberpipe.physics.geometry import segment_contact
from fiberpipe.physics.resistance import resistance_functions
from fiberpipe.scene import ConfigError, load_scene

pytestmark = pytest.mark.filterwarnings("ignore:the smallest box side")


def frame_along(p):
    """A frame (rows x, y, p) whose third axis is p."""
    p = np.asarray(p, float) / np.linalg.norm(p)
    ref = np.array([0.0, 1.0, 0.0]) if abs(p[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
    x = np.cross(ref, p)
    x /= np.linalg.norm(x)
    return np.stack([x, np.cross(p, x), p])


def rotation(v):
    """Active rotation matrix of the rotation vector v."""
    th = np.linalg.norm(v)
    k = v / th
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(th) * K + (1 - math.cos(th)) * K @ K


def backend(cfg, coms, frames):
    """A backend for fibers with centres of mass (F, 3) and segment frames (F, N, 3, 3) (or first frames (F, 3, 3),
    grown in the scene's equilibrium shape)."""
    base = {"model": "flexible", "aspect_ratio": 25.0, "segments": 5, "box": [200.0] * 3, "allow_small_box": True,
            "stiffness": 0.05, "dt": 1e-3, "t_end": 1000.0}  # fmt: skip
    sc = load_scene({**base, "n_fibers": len(coms), **cfg})
    frames = np.asarray(frames, float)
    if frames.ndim == 3:
        frames = fx.chain_frames(frames, fx.equilibrium_rotation(sc.bend_angle, sc.twist_angle), sc.segments)
    q = fx.quaternion_from_matrix(frames).reshape(1, -1, 4)
    st = FlexibleState.fresh(np.asarray(coms, float)[None], q, np.array([sc.box]), sc.segment_half_length)
    return sc, NumpyFlexibleBackend(sc, st)


def energy(b):
    return float(b.model.elastic_energy(b._eval[0]).sum())


# ---- shape ----------------------------------------------------------------------------------------------------
def test_curved_fiber_at_rest_keeps_its_equilibrium_shape_exactly():
    sc, b = backend({"bend_angle": 0.6, "twist_angle": 0.3, "shear_rate": 0.0}, [[3.0, -2.0, 1.0]], [frame_along([1, 2, 3])])
    start = b.state.copy()
    assert energy(b) < 1e-20
    b.advance(500)
    assert np.max(np.abs(b.state.position - start.position)) < 1e-12
    assert np.max(np.abs(b.state.quaternion - start.quaternion)) < 1e-12
    assert energy(b) < 1e-20


def test_bent_fiber_relaxes_to_its_equilibrium_shape_with_zero_elastic_energy():
    rng = np.random.default_rng(3)
    th, ph = 0.6, 0.3
    frames = fx.chain_frames(np.eye(3)[None], fx.equilibrium_rotation(th, ph), 5)[0]
    bent = np.stack([f @ rotation(rng.normal(size=3) * 0.15).T for f in frames])
    sc, b = backend({"bend_angle": th, "twist_angle": ph, "shear_rate": 0.0, "dt": 1.25e-3}, [[0.0, 0.0, 0.0]], [bent])
    e0 = energy(b)
    assert e0 > 1.0
    b.advance(4000)  # t = 5: about 30 e-foldings of the slowest mode
    assert energy(b) < 1e-14 * e0
    ev = b._eval[0]
    assert np.max(ev.theta) < 1e-7 and np.max(ev.phi) < 1e-7
    # consecutive frames are related by R_eq again: the shape is the equilibrium one
    R = b.model.frames(b.state.quaternion[0])
    r_eq = fx.equilibrium_rotation(th, ph)
    assert np.allclose(R[1:], r_eq @ R[:-1], atol=1e-7)


def test_joints_stay_closed_and_velocities_satisfy_them_in_shear():
    sc, b = backend({"bend_angle": 0.6, "twist_angle": 0.2, "dt": 1e-3}, [[0.0, 0.0, 10.0]], [frame_along([1, 0.3, 1])])
    worst = 0.0
    l = sc.segment_half_length
    for _ in range(20):
        b.advance(b.state.step + 100)
        pos = b.state.position[0].reshape(1, 5, 3)
        p = b.state.orientation[0].reshape(1, 5, 3)
        worst = max(worst, float(fx.joint_gaps(pos, p, l).max()))
        ev = b._eval[0]
        mismatch = fx.joint_mismatch(ev.u.reshape(1, 5, 3), ev.omega.reshape(1, 5, 3), p, l)
        assert np.max(np.abs(mismatch)) < 1e-10
    assert worst < 1e-8  # thesis target; regrowth keeps it at round-off
    assert energy(b) > 0  # the flow does bend it


def composite_shape_factor(sc):
    """lambda of a straight chain of N segment spheroids without hydrodynamic interactions:
    (C1 Y^A sum s_k^2 + N Y^H) / (C1 Y^A sum s_k^2 + N Y^C), s_k the segment centres along the axis."""
    res, N, l = sc.resistance, sc.segments, sc.segment_half_length
    s2 = np.sum((2 * l * (np.arange(N) - (N - 1) / 2)) ** 2)
    c1 = 3 / (4 * l * l)
    return (c1 * res.Y_A * s2 + N * res.Y_H) / (c1 * res.Y_A * s2 + N * res.Y_C)


@pytest.mark.slow
def test_straight_fiber_in_shear_has_the_jeffery_period_of_its_segment_chain():
    """A stiff straight fiber rotates in a Jeffery orbit (flow-gradient plane) with T = 4 pi / sqrt(1 - lambda^2)
    of the rigid chain of its segments. Note: this is ~20 % shorter than 2 pi (r_e + 1/r_e) of a rigid rod with
    r_e = 0.7 r_p, because the segments have no hydrodynamic interaction (docs/flexible.md)."""
    sc, b = backend({"aspect_ratio": 12.0, "segments": 4, "stiffness": 0.02, "dt": 4e-3, "bend_angle": 0.0}, [[0.0, 0.0, 0.0]], [frame_along([0, 0, 1])])
    lam = composite_shape_factor(sc)
    expected = 4 * math.pi / math.sqrt(1 - lam * lam)
    l, prev, crossings = sc.segment_half_length, None, []
    while len(crossings) < 2 and b.state.step * sc.dt < 2 * expected:
        b.advance(b.state.step + 1)
        pos, p = b.state.position[0], b.state.orientation[0]
        e = pos[-1] + l * p[-1] - pos[0] + l * p[0]
        if prev is not None and prev * e[0] < 0 and abs(e[2]) > abs(e[0]):
            crossings.append(b.state.step * sc.dt)
        prev = e[0]
    period = 2 * (crossings[1] - crossings[0])
    assert period == pytest.approx(expected, rel=0.02)
    assert abs(b.state.orientation[0][:, 1]).max() < 1e-9  # stays in the flow-gradient plane
    rigid = resistance_functions(sc.aspect_ratio).jeffery_period
    assert 0.75 < period / rigid < 0.85  # the known difference to the rigid model (see docstring)


# ---- time-step limit of the elastic modes ----------------------------------------------------------------------
def test_chain_mode_factor_is_the_largest_eigenvalue_of_the_path_laplacian():
    for n in range(2, 12):
        lap = 2 * np.eye(n) - np.eye(n, k=1) - np.eye(n, k=-1)
        lap[0, 0] = lap[-1, -1] = 1  # free ends: the end segments have one joint
        assert fx.chain_mode_factor(n) == pytest.approx(np.linalg.eigvalsh(lap).max(), rel=1e-12)
    assert fx.chain_mode_factor(2) == pytest.approx(2.0) and fx.chain_mode_factor(1000) == pytest.approx(4.0, rel=1e-5)


def perturbed_energy_gain(bend: float, dt_factor: float, segments: int, aspect_ratio: float, steps: int = 3000):
    """E_elas after ``steps`` steps / E_elas at the start of a fiber whose joints are perturbed by ~0.01 rad, at
    dt = dt_factor x the straight-chain limit (elastic_stability_limit without the bent-shape margin)."""
    rng = np.random.default_rng(3)
    frames = fx.chain_frames(np.eye(3)[None], fx.equilibrium_rotation(bend, 0.0), segments)[0]
    bent = np.stack([f @ rotation(rng.normal(size=3) * 0.01).T for f in frames])
    res = resistance_functions(aspect_ratio / segments)
    straight_limit = fx.elastic_stability_limit(0.05, segments, 0.0, res)
    sc, b = backend({"bend_angle": bend, "shear_rate": 0.0, "segments": segments, "aspect_ratio": aspect_ratio, "dt": 1e-5},
                    [[0.0, 0.0, 0.0]], [bent])  # fmt: skip
    b.scene = sc = dataclasses.replace(sc, dt=dt_factor * straight_limit)  # past the scene's own check on purpose
    e0 = energy(b)
    b.advance(steps)
    return energy(b) / e0


@pytest.mark.slow  # ~30 s for the three
@pytest.mark.parametrize("segments, aspect_ratio", [(3, 30.0), (5, 25.0), (5, 75.0)])
def test_a_straight_fiber_is_stable_just_below_the_predicted_limit_and_unstable_just_above(segments, aspect_ratio):
    """Linear stability of AB2 on the twist modes (physics.flexible.elastic_stability_limit): exact for a straight
    fiber, so 3 % either side decides (measured critical / prediction: 1.00 for N_seg = 3 and 5)."""
    assert perturbed_energy_gain(0.0, 0.97, segments, aspect_ratio) < 1e-2  # decays (slow bending modes remain)
    assert perturbed_energy_gain(0.0, 1.03, segments, aspect_ratio) > 1.0


@pytest.mark.slow  # > 7 s on the 2-core machine: the default set stays under 5 min
def test_a_bent_fiber_needs_the_margin_and_is_stable_with_it():
    """A bent shape couples bending and twisting and lowers the limit (0.86 of the straight one at bend 0.9, N_seg
    = 4): unstable at the straight-chain limit, stable at BENT_SHAPE_MARGIN of it, the limit the scene enforces."""
    assert perturbed_energy_gain(0.9, 1.0, 4, 20.0) > 1.0
    assert perturbed_energy_gain(0.9, fx.BENT_SHAPE_MARGIN, 4, 20.0) < 1e-3


def test_a_scene_beyond_the_elastic_limit_is_rejected_with_the_allowed_range():
    limit = fx.elastic_stability_limit(0.05, 5, 0.6, resistance_functions(5.0))
    base = {"model": "flexible", "aspect_ratio": 25.0, "segments": 5, "bend_angle": 0.6, "n_fibers": 1,
            "box": [200.0] * 3, "allow_small_box": True, "t_end": 1.0, "output": {"every": 0.5, "series_every": 10}}  # fmt: skip
    load_scene({**base, "dt": 1e-3})  # below the limit: fine
    with pytest.raises(ConfigError, match=rf"'dt'.*must be below {limit:.4g}"):
        load_scene({**base, "dt": 2.5e-3})


# ---- friction -------------------------------------------------------------------------------------------------
def crossed_pair(mu, h0=0.1, attraction=0.0, shift=(0.0, 0.0, 0.0), shear=1.0, box=200.0, tilt=22.5):
    """Fiber A along y through the origin and straight fiber B above it, their middle segments (2 and 7) touching at
    h0 with normal n = (-sin a, 0, cos a), a = ``tilt`` degrees from the gradient axis, and B along (cos a, 0, sin a).
    The shear flow presses B onto A (n.E.n < 0) and, since n is not a principal axis of E, slides it across A."""
    a = math.radians(tilt)
    n = np.array([-math.sin(a), 0.0, math.cos(a)])
    coms = np.array([np.zeros(3), (2 + h0) * n]) + np.asarray(shift)
    first = np.stack([frame_along([0, 1, 0]), frame_along([math.cos(a), 0, math.sin(a)])])
    cfg = {"bend_angle": 0.0, "stiffness": 0.1, "friction": mu, "attraction": attraction, "shear_rate": shear, "box": [box] * 3}
    return backend(cfg, coms, first)


def free_slip(b, a=2, c=7):
    """Tangential relative velocity at the a-c contact from the final velocities (computed from scratch)."""
    st, ev, sc = b.state, b._eval[0], b.scene
    p, r = st.orientation[0], st.position[0]
    s = space.minimum_image(r[c] - r[a], st.box[0], st.le_offset[0])
    cc = segment_contact(s[None], p[a][None], p[c][None], sc.segment_half_length)
    n = cc.normal[0]
    Ga = cc.u[0] * p[a] + 0.5 * cc.gap[0] * n
    Gb = cc.t[0] * p[c] - 0.5 * cc.gap[0] * n
    du = ev.u[a] + np.cross(ev.omega[a], Ga) - ev.u[c] - np.cross(ev.omega[c], Gb)
    return np.linalg.norm(du - (du @ n) * n), cc.gap[0] - 2


def test_crossed_fibers_pressed_together_do_not_slide_with_large_friction_and_slide_without():
    slips = {}
    for mu in (0.0, 1e3):
        sc, b = crossed_pair(mu)
        seen = []
        for _ in range(10):
            b.advance(b.state.step + 50)
            slip, h = free_slip(b)
            assert h < sc.friction_cutoff  # still pressed together by the flow
            assert b._eval[0].friction_contacts == (1 if mu else 0)
            seen.append(slip)
        slips[mu] = np.array(seen)
    assert slips[0.0].min() > 1.0  # sliding at about the shear velocity across the contact
    assert slips[1e3].max() < 1e-2  # stuck: only the lag of X in Switzer's two-step method remains
    assert slips[1e3].max() < 1e-2 * slips[0.0].min() and slips[1e3][-1] < slips[1e3][0]


def test_friction_phase_velocities_have_no_slip_exactly():
    """Within the friction solve (velocities with this step's friction and the previous X), slip is zero to round-off."""
    sc, b = crossed_pair(1e3, h0=0.15)
    m, st = b.model, b.state
    ev = b._eval[0]  # X_prev = 0 at the fresh state, so the friction-phase velocities are u, omega without X
    fc = ev.friction
    assert fc.held.all() and fc.a.size == 1
    p = st.orientation[0]
    du_x, dw_x = m.joint_velocities(p, ev.X)
    u, w = ev.u - du_x, ev.omega - dw_x
    du = u[fc.a] + np.cross(w[fc.a], fc.G_a) - u[fc.b] - np.cross(w[fc.b], fc.G_b)
    du -= np.einsum("ck,ck->c", du, fc.normal)[:, None] * fc.normal
    assert np.max(np.abs(du)) < 1e-12


def test_breaking_happens_exactly_when_friction_exceeds_mu_times_the_normal_force():
    _, b = crossed_pair(1e6, h0=0.15)
    fc = b._eval[0].friction
    ratio = float(np.linalg.norm(fc.force[0]) / abs(fc.normal_force[0]))
    assert 0.01 < ratio < 100
    for mu, holds in ((ratio * (1 + 1e-9), True), (ratio * (1 - 1e-9), False)):
        _, b = crossed_pair(mu, h0=0.15)
        ev = b._eval[0]
        assert ev.friction_contacts == int(holds) and ev.friction_candidates == 1
        assert bool(ev.friction.held[0]) is holds
        if not holds:  # a broken contact carries no friction (mu_kin = 0) but keeps its normal force
            assert np.all(ev.friction_force == 0.0) and np.any(ev.normal_force != 0.0)


def test_friction_across_the_sheared_boundary_uses_the_image_velocity():
    """The same pair straddling the z face gives the same friction (correction D6)."""
    _, inside = crossed_pair(1e3, h0=0.15, box=120.0)
    _, across = crossed_pair(1e3, h0=0.15, box=120.0, shift=(0.0, 0.0, 60.0 - 0.75))
    f_in, f_across = inside._eval[0].friction, across._eval[0].friction
    assert f_across.image.tolist() == [-1.0]  # B is wrapped to the bottom; its image above A is one box up
    assert np.allclose(f_in.force, f_across.force, atol=1e-10, rtol=1e-8)
    assert np.linalg.norm(f_in.force) > 0.01


def test_contact_forces_conserve_momentum_and_angular_momentum():
    _, b = crossed_pair(1e3, h0=0.15)
    ev, st = b._eval[0], b.state
    f = ev.normal_force + ev.friction_force
    assert np.allclose(f.sum(axis=0), 0.0, atol=1e-12)
    # the contact torques about each centre plus r x F balance (the pair does not cross the boundary)
    model = b.model
    r = st.position[0]
    fc = ev.friction
    t = np.zeros_like(r)
    np.add.at(t, fc.a, np.cross(fc.G_a, fc.force))
    np.add.at(t, fc.b, np.cross(fc.G_b, -fc.force))
    total = np.cross(r, ev.friction_force).sum(axis=0) + t.sum(axis=0)
    assert np.allclose(total, 0.0, atol=1e-10)
    assert model.mu == 1e3


def test_attraction_gives_the_mechanical_equilibrium_separation_of_eq_4_4():
    a_n = 20.0
    sc, b = crossed_pair(0.0, h0=0.14, attraction=a_n, shear=0.0)
    b.advance(1500)  # the contact force also bends both fibers, whose slowest mode relaxes at ~ 8 / t_s
    h_eq = fx.equilibrium_separation(sc.f_rep, sc.a_rep, a_n, sc.a_att)
    _, h = free_slip(b)
    assert h == pytest.approx(h_eq, abs=1e-6)
    assert h_eq == pytest.approx((20 - math.sqrt(400 - 4 * 35 * math.log(150 / 20))) / 70)


@pytest.mark.slow  # > 7 s on the 2-core machine: the default set stays under 5 min
def test_an_attractive_contact_holds_h_eq_within_its_limit_and_oscillates_silently_beyond():
    """contact_stability_limit: at that dt the pair settles at h_eq of Eq. 4.4; at 2.5x it keeps oscillating about
    it without any overlap the run checks could catch (why the suggestion computes this limit instead of probing)."""
    a_n = 50.0
    sc, _ = crossed_pair(0.0, h0=0.14, attraction=a_n, shear=0.0)
    h_eq = fx.equilibrium_separation(sc.f_rep, sc.a_rep, a_n, sc.a_att)
    limit = fx.contact_stability_limit(sc.f_rep, sc.a_rep, a_n, sc.a_att, sc.resistance)
    deviation = {}
    for factor in (1.0, 2.5):
        sc, b = crossed_pair(0.0, h0=0.14, attraction=a_n, shear=0.0)
        b.scene = dataclasses.replace(sc, dt=factor * limit)
        b.advance(int(1.5 / (factor * limit)))
        deviation[factor] = abs(free_slip(b)[1] - h_eq)
        assert b.observe()[0].max_overlap < sc.max_overlap
    assert deviation[1.0] < 1e-5 and deviation[2.5] > 1e-3


# ---- cessation of shear ---------------------------------------------------------------------------------------
@pytest.mark.slow
def test_elastic_energy_after_cessation_is_zero_without_friction_and_positive_with_it():
    """A small, concentrated suspension of curved fibers (nL^3 ~ 19) is sheared to strain 3, then left at rest
    (Ch. 4's ND protocol, shortened). Friction (mu = 15) locks the deformed contacts of the flocs; without friction
    the fibers slide apart and relax to their equilibrium shapes (E_elas decays exponentially to zero)."""
    from fiberpipe.engine.flexible import initial_flexible_state

    base = {"model": "flexible", "aspect_ratio": 25.0, "segments": 5, "n_fibers": 20, "box": [55.0] * 3,
            "allow_small_box": True, "stiffness": 0.05, "dt": 4e-4, "t_end": 5.0, "seed": 2,
            "protocol": {"kind": "none", "rest_from": 3.0}}  # fmt: skip
    final = {}
    for mu in (0.0, 15.0):
        sc = load_scene({**base, "friction": mu})
        b = NumpyFlexibleBackend(sc, initial_flexible_state(sc))
        b.advance(int(round(3.0 / sc.dt)))
        at_cessation = energy(b) / sc.n_fibers
        assert at_cessation > 0.03  # the flow deformed the fibers
        b.advance(sc.n_steps)
        final[mu] = energy(b) / sc.n_fibers
        if mu:
            assert b._eval[0].friction_contacts >= 5  # the flocs are held by static friction
    assert final[0.0] < 1e-4  # relaxed by four orders of magnitude in 2 t_s (and still falling)
    assert final[15.0] > 0.02 and final[15.0] > 1e3 * final[0.0]
