"""``interaction.units``: the thesis's law as printed (f_rep, f_att in F_s, which scales with the time unit) or the
repulsion held fixed in k_B T / b (scene.thermal_force_unit), converted per replica, on every rigid backend."""
from __future__ import annotations

import math

import numpy as np
import pytest

from fiberpipe.backends.numpy_backend import NumpyBackend
from fiberpipe.engine.rigid import RigidModel
from fiberpipe.physics.resistance import resistance_functions
from fiberpipe.scene import ROTATIONAL_TIME_SCALE_BELOW_PECLET, ConfigError, build_scene, thermal_force_unit
from parity import compare_records, compare_states, sheared_start

BASE = dict(aspect_ratio=5.0, n_fibers=60, volume_fraction=0.05, dt=1e-5, t_end=1e-3, allow_small_box=True,
            output=dict(every=1e-4, series_every=10), seed=3)


def _scene(units="thermal", **kw):
    it = {"f_rep": 2.0, "a_rep": 20.0, "f_att": 0.5, "a_att": 35.0, "units": units, **kw.pop("interaction", {})}
    base = {k: v for k, v in BASE.items() if not (k == "volume_fraction" and "box" in kw)}
    return build_scene({**base, "interaction": it, **kw})


def test_thermal_force_unit_is_kT_over_b_from_the_physical_scales():
    """(k_B T / b) / F_s from dimensional values: k_B T = 8 pi eta0 l^3 Y^C D_R (Eq. 2.62), F_s = 6 pi eta0 b l / t_s
    (Eq. 2.59), for t_s = 1/D_R and t_s = 1/shear rate (Eq. 2.60)."""
    eta0, b, rp, d_r, shear = 1e-3, 2.8e-9, 14.0, 1.7e3, 4.1e4  # SI units
    yc = resistance_functions(rp).Y_C
    l = rp * b
    kT = 8.0 * math.pi * eta0 * l**3 * yc * d_r
    for t_s in (1.0 / d_r, 1.0 / shear):
        f_s = 6.0 * math.pi * eta0 * b * l / t_s
        assert thermal_force_unit(rp, yc, d_r * t_s) == pytest.approx(kT / b / f_s, rel=1e-13)


def test_thermal_force_unit_is_the_one_of_the_brownian_force():
    """Fluctuation-dissipation: the Brownian force amplitude of the scene (Eq. 2.81 scaled by D_R*) squared is
    2 (k_B T/b) / dt in F_s^2 per unit of A*, so its k_B T is the same unit the interaction converts with."""
    for pe in (0.0, 3e-3, 0.05, 7.0):
        sc = _scene(peclet=pe)
        (a_f,), (k,) = sc.force_noise_amplitudes(), sc.force_unit_factors()
        assert 0.5 * a_f * a_f * sc.dt == pytest.approx(k, rel=1e-13)


def test_the_same_physical_force_on_both_sides_of_the_time_scale_boundary():
    """f_rep = 2 k_B T / b at Pe = 5e-3 (t_s = 1/D_R) and Pe = 2e-2 (t_s = 1/shear rate): the F_s values differ by
    t_s(above) / t_s(below) = D_R / shear rate = 1/Pe exactly, i.e. the force in newtons is the same, while the
    thesis's law (units: thesis) keeps the number and so drops 50x in k_B T / b from one side to the other."""
    below, above = 5e-3, 2e-2
    assert below < ROTATIONAL_TIME_SCALE_BELOW_PECLET <= above
    lo, hi = _scene(peclet=below), _scene(peclet=above)
    assert (lo.time_scale, hi.time_scale) == ("rotational_diffusion", "shear")
    (f_lo, a_lo, g_lo, b_lo), = lo.normal_force_laws()
    (f_hi, a_hi, g_hi, b_hi), = hi.normal_force_laws()
    assert f_hi * above == pytest.approx(f_lo, rel=1e-14) and g_hi * above == pytest.approx(g_lo, rel=1e-14)
    assert (a_lo, b_lo) == (a_hi, b_hi) == (20.0, 35.0)  # ranges in b: the length unit does not change
    k = 4.0 / 3.0 * 25.0 * lo.resistance.Y_C
    assert f_lo == pytest.approx(2.0 * k, rel=1e-14) and g_lo == pytest.approx(0.5 * k, rel=1e-14)
    th_lo, th_hi = _scene("thesis", peclet=below), _scene("thesis", peclet=above)
    assert th_lo.normal_force_laws() == th_hi.normal_force_laws() == ((2.0, 20.0, 0.5, 35.0),)
    assert th_lo.units()["interaction_force_unit"] == "F_s" and "k_B T" in lo.units()["interaction_force_unit"]


def test_a_list_of_peclet_numbers_gives_each_replica_its_own_force():
    sc = _scene(peclet=[0.02, 0.5, 3.0], replicas=3)
    laws = sc.normal_force_laws()
    for (f, *_), pe in zip(laws, sc.peclet):
        assert f * pe == pytest.approx(laws[0][0] * 0.02, rel=1e-14)
    assert _scene("thesis", peclet=[0.02, 0.5], replicas=2).force_unit_factors() == (1.0, 1.0)


def test_contact_forces_scale_with_the_replica_unit():
    """One crossed pair in two replicas of Pe 0.05 and 0.5 (t_s = 1/shear rate): the force and torque in F_s of the
    second are 1/10 of the first's, bit for bit up to rounding."""
    sc = _scene(peclet=[0.05, 0.5], replicas=2, n_fibers=2, box=[60.0, 60.0, 60.0])
    model = RigidModel(sc)
    pos = np.array([[30.0, 30.0, 30.0], [30.0, 30.0, 32.03]])
    p = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    i, j = np.array([0]), np.array([1])
    a, b = (model.interactions(pos, p, np.array(sc.box), 0.0, i, j, r) for r in (0, 1))
    assert a.contacts == 1 and abs(a.force[0, 2]) > 0
    f_expected = sc.normal_force_laws()[0][0] * math.exp(-20.0 * 0.03) - sc.normal_force_laws()[0][2] * math.exp(-35.0 * 0.03**2)
    assert a.force[1, 2] == pytest.approx(f_expected, rel=1e-12)
    np.testing.assert_allclose(b.force, 0.1 * a.force, rtol=1e-13, atol=0)
    np.testing.assert_allclose(b.virial, 0.1 * a.virial, rtol=1e-13, atol=1e-300)


@pytest.mark.parametrize("bad", ["kT", "Thermal", 1, None])
def test_unknown_units_name_the_key(bad):
    with pytest.raises(ConfigError, match=r"interaction\.units.*thesis.*thermal"):
        _scene(bad, peclet=1.0)


def test_thermal_units_need_brownian_motion():
    with pytest.raises(ConfigError, match=r"interaction\.units.*brownian"):
        _scene(peclet=1.0, brownian=False)


# ---- the compiled rigid backends: per-replica force units (RP_FORCE_UNIT) --------------------------------------------
def _parity_scene(**kw):
    """Two sheared replicas with different force units (thermal law, Pe 0.05 and 0.4) and frequent contacts."""
    base = dict(aspect_ratio=5.0, n_fibers=250, volume_fraction=0.08, peclet=[0.05, 0.4], replicas=2, dt=2e-5, t_end=2e-3,
                init="random", output=dict(every=2e-4, series_every=10), seed=11,
                interaction=dict(f_rep=0.5, a_rep=3.0, cutoff=1.0, units="thermal"), neighbour=dict(skin=1.5),
                max_overlap=1.5)
    base.update(kw)
    return build_scene(base)



@pytest.mark.slow  # ~6 s on 2 cores: 2 x 250 fibers, 50 steps on both backends
def test_cpu_backend_reads_each_replicas_force_unit(cpu):
    scene = _parity_scene(backend="cpu")
    assert scene.force_unit_factors()[0] == pytest.approx(8.0 * scene.force_unit_factors()[1], rel=1e-14)
    state = sheared_start(scene, [7.3, -11.9])
    ref, eng = NumpyBackend(scene, state), cpu(scene, state)
    for target in (25, 50):
        compare_records(ref.advance(target), eng.advance(target), 1e-12)
    assert min(r.contacts for r in ref.observe()) > 0  # both replicas have contacts: their force units are used
    compare_states(ref.state, eng.state, 1e-12)


def test_the_run_log_states_the_units_and_each_replicas_force():
    from fiberpipe.engine.plan import model_plan

    sc = _scene(peclet=[0.02, 0.2], replicas=2)
    line = next(x for x in model_plan(sc) if x.startswith("repulsion units"))
    assert "2 k_B T / b" in line and all(f"{law[0]:.4g}" in line for law in sc.normal_force_laws())
    assert not any(x.startswith("repulsion units") for x in model_plan(_scene("thesis", peclet=0.02)))
