"""Dilute Brownian spheroids in shear: the ``stress: spheroid`` model against classical theory no one here wrote.

References: Simha's zero-shear intrinsic viscosity of prolate spheroids (5.81 at axis ratio 5, 13.63 at 10) and the
steady orientation distribution of a Brownian spheroid in shear from a spherical-harmonic Galerkin solve of the
Fokker-Planck equation (tests/fokker_planck.py), combined with the Kim-Karrila stresslet of the torque-free
spheroid and the Brownian stress 3 n kT lambda (<pp> - I/3) (docs/simulator.md, "Particle stress").
k = (eta_r - 1)/(n l^3) is the dilute viscosity per fiber.
"""
from __future__ import annotations

import numpy as np
import pytest
from fokker_planck import sample_orientations, steady_state

from fiberpipe.backends.numpy_backend import NumpyBackend
from fiberpipe.engine.state import State
from fiberpipe.physics import quaternion, stress
from fiberpipe.physics.resistance import resistance_functions
from fiberpipe.scene import build_scene

SHEAR = np.zeros((3, 3))
SHEAR[2, 0] = 1.0  # G[a, b] = dU_b/dx_a for U = z e_x


def _l_max(peclet: float) -> int:
    return 12 if peclet < 5 else (20 if peclet < 50 else 32)


def theory_k(aspect_ratio: float, peclet: float) -> float:
    """k = (eta_r - 1)/(n l^3) of torque-free Brownian spheroids (t_s = 1/shear rate, D_R* = 1/Pe)."""
    res = resistance_functions(aspect_ratio)
    fp = steady_state(res.jeffery_shape_factor, peclet, _l_max(peclet))
    return 4.0 * np.pi * stress.torque_free_spheroid_stress(fp.m2, fp.m4, SHEAR, res, 1.0 / peclet)[0, 2]


# ---- exact: formulas and Fokker-Planck moments, no simulation -------------------------------------------------------
@pytest.mark.parametrize("axis_ratio,simha", [(5.0, 5.81), (10.0, 13.63)])
def test_simha_intrinsic_viscosity_in_the_weak_flow_limit(axis_ratio, simha):
    """[eta] = (eta_r - 1)/phi_h at Pe -> 0, phi_h the spheroids' volume fraction n (4 pi/3) l^3 / r_e^2."""
    rp = axis_ratio / 0.7
    k = theory_k(rp, 1e-3)
    assert k / (4.0 * np.pi / 3.0 / axis_ratio**2) == pytest.approx(simha, abs=0.006)


def test_galerkin_weak_flow_and_sphere_limits():
    """<p_x p_z> = lambda Pe / 30 + O(Pe^3) (first-order perturbation of the isotropic state); a sphere's
    resistance functions give Einstein's 5/2."""
    lam = resistance_functions(10.0).jeffery_shape_factor
    fp = steady_state(lam, 1e-2, 8)
    assert fp.m2[0, 2] == pytest.approx(lam * 1e-2 / 30.0, rel=1e-4)
    assert np.trace(fp.m2) == pytest.approx(1.0, abs=1e-12)
    near_sphere = resistance_functions(1.0001 / 0.7)
    assert 0.5 * (near_sphere.X_M + 2 * near_sphere.Y_M + 2 * near_sphere.Z_M) == pytest.approx(2.5, rel=1e-3)


@pytest.mark.parametrize("peclet", [0.1, 1.0, 10.0, 100.0])
def test_per_fiber_stress_formulas_reproduce_the_moment_form(peclet):
    """The simulator's per-fiber spheroid stresslet (with the Jeffery p_dot) and Brownian stress, averaged over the
    Fokker-Planck distribution on its quadrature grid, equal the moment form torque_free_spheroid_stress."""
    rp = 10.0
    res = resistance_functions(rp)
    lam = res.jeffery_shape_factor
    fp = steady_state(lam, peclet, _l_max(peclet))
    p = fp.axes.reshape(3, -1).T
    w = (fp.psi * fp.weights).ravel()
    E = 0.5 * (SHEAR + SHEAR.T)
    Ep = p @ E
    p_dot = p @ (0.5 * (SHEAR - SHEAR.T)) + lam * (Ep - np.sum(p * Ep, axis=1, keepdims=True) * p)
    volume = 4.0 * np.pi * rp**3  # so that prefactor x sum = per-fiber stress in 4 pi eta0 l^3/t_s units
    sl = np.zeros((3, 3))
    br = np.zeros((3, 3))
    for k in range(len(w)):
        sl += w[k] * stress.stresslet_stress(p[k:k + 1], p_dot[k:k + 1], SHEAR, rp, volume, "spheroid", res)
        br += w[k] * stress.brownian_stress(p[k:k + 1], rp, stress.brownian_coefficient("spheroid", res), 1.0 / peclet, volume)
    expected = stress.torque_free_spheroid_stress(fp.m2, fp.m4, SHEAR, res, 1.0 / peclet)
    np.testing.assert_allclose(sl + br, expected, atol=1e-13)


@pytest.mark.parametrize("form", stress.STRESS_FORMS)
@pytest.mark.parametrize("rp", [4.0, 14.0, 50.0])
def test_zero_shear_intrinsic_viscosity_is_the_weak_flow_limit_of_the_per_fiber_stress(form, rp):
    """k_0 of stress.zero_shear_intrinsic_viscosity against the simulator's per-fiber stresslet (Jeffery p_dot) and
    Brownian stress averaged over the Galerkin Fokker-Planck distribution at Pe = 1e-3 (t_s = 1/D_R, shear rate Pe):
    equal up to the O(Pe^2) correction."""
    pe = 1e-3
    res = resistance_functions(rp)
    lam = res.jeffery_shape_factor
    fp = steady_state(lam, pe, 8)
    p = fp.axes.reshape(3, -1).T
    w = (fp.psi * fp.weights).ravel()
    G = pe * SHEAR
    E = 0.5 * (G + G.T)
    Ep = p @ E
    p_dot = p @ (0.5 * (G - G.T)) + lam * (Ep - np.sum(p * Ep, axis=1, keepdims=True) * p)
    volume = rp**3  # prefactor x sum = stress per n l^3
    total = 0.0
    for k in range(len(w)):
        total += w[k] * (stress.stresslet_stress(p[k:k + 1], p_dot[k:k + 1], G, rp, volume, form, res)
                         + stress.brownian_stress(p[k:k + 1], rp, stress.brownian_coefficient(form, res), 1.0, volume))[0, 2]
    k_0 = stress.zero_shear_intrinsic_viscosity(form, rp, res)
    assert total / pe == pytest.approx(k_0, rel=1e-5)
    phi = 0.01
    n_l3 = phi * rp**3 / (2 * np.pi * rp + 4 * np.pi / 3)
    assert stress.dilute_zero_shear_viscosity(form, rp, phi, res) == pytest.approx(1.0 + k_0 * n_l3, rel=1e-15)


def test_the_thesis_form_is_the_slender_body_leading_order():
    """For lambda = 1 and p_dot the Jeffery rate the thesis bracket is pp (p.E.p), Batchelor's leading order; the
    spheroid's X^M term tends to the same with ln(2 r_p) -> ln(2 r_e) - 3/2 (Kim-Karrila Table 3.4)."""
    rng = np.random.default_rng(3)
    p = rng.normal(size=(5, 3))
    p /= np.linalg.norm(p, axis=1, keepdims=True)
    E = 0.5 * (SHEAR + SHEAR.T)
    Ep = p @ E
    pEp = np.sum(p * Ep, axis=1)
    p_dot = p @ (0.5 * (SHEAR - SHEAR.T)) + Ep - pEp[:, None] * p
    np.testing.assert_allclose(stress.thesis_stresslet_bracket(p, p_dot, SHEAR), np.einsum("n,na,nb->ab", pEp, p, p), atol=1e-14)
    re = 0.7 * 1e4
    res = resistance_functions(1e4)
    assert (5.0 / 3.0) * 1.5 * res.X_M == pytest.approx(1.0 / (3.0 * (np.log(2 * re) - 1.5)), rel=2e-3)


# ---- simulation: NumpyBackend, stress: spheroid, noise: euler -------------------------------------------------------
def _simulated_k(peclet: float, *, n: int, t_run: float, dt: float, replicas: int, seed: int = 7, rp: float = 10.0):
    """Mean k and its standard error from runs started in the Fokker-Planck steady state (no transient)."""
    cfg = dict(aspect_ratio=rp, n_fibers=n, volume_fraction=0.002, peclet=peclet, replicas=replicas, dt=dt, t_end=t_run,
               interaction=dict(f_rep=0.0), output=dict(every=t_run, series_every=5), stress="spheroid", noise="euler",
               seed=seed, allow_small_box=True)
    scene = build_scene(cfg)
    fp = steady_state(scene.resistance.jeffery_shape_factor, peclet, _l_max(peclet))
    rng = np.random.default_rng(seed)
    box = np.asarray(scene.box)
    pos = rng.uniform(-0.5, 0.5, size=(replicas, n, 3)) * box
    axes = np.stack([sample_orientations(fp, n, rng) for _ in range(replicas)])
    state = State.fresh(pos, quaternion.from_axis(axes), np.tile(box, (replicas, 1)))
    records = NumpyBackend(scene, state).advance(scene.n_steps)
    density = n * rp**3 / scene.volume
    k = np.array([[r.stress[2] for r in records if r.replica == q] for q in range(replicas)]) / scene.shear_rates[0] / density
    # replicas are the independent samples (a time series is correlated over 1/(6 D_R*) and, at high Pe, over orbits)
    means = k.mean(axis=1)
    return means.mean(), means.std(ddof=1) / np.sqrt(replicas)


def _assert_within(sim, se, ref):
    print(f"k simulated {sim:.4f} +- {se:.4f}, Fokker-Planck {ref:.4f}")
    assert abs(sim - ref) <= 3.0 * se + 0.02 * abs(ref), (sim, se, ref)


def test_dilute_viscosity_at_pe_10_fast():
    """Pe = 10: a short run (fast set) within 3 standard errors + 2 % of the Fokker-Planck k = 0.5084."""
    sim, se = _simulated_k(10.0, n=80, t_run=0.8, dt=4e-3, replicas=6)
    ref = theory_k(10.0, 10.0)
    assert ref == pytest.approx(0.5084, abs=1e-4)
    _assert_within(sim, se, ref)


@pytest.mark.slow
@pytest.mark.parametrize("peclet,n,t_run,dt,replicas", [(0.1, 400, 2.0, 1e-3, 5), (1.0, 200, 5.0, 2e-3, 5),
                                                         (10.0, 200, 6.0, 4e-3, 6), (100.0, 250, 45.0, 1e-2, 8)])
def test_dilute_viscosity_against_fokker_planck(peclet, n, t_run, dt, replicas):
    """k at Pe = 0.1, 1, 10 and 100 (the high-Pe regime: one Jeffery period) within 3 s.e. + 2 % (~1-2 min each)."""
    sim, se = _simulated_k(peclet, n=n, t_run=t_run, dt=dt, replicas=replicas)
    _assert_within(sim, se, theory_k(10.0, peclet))
