"""The thesis code's overlap cap of the linked-fiber normal force (``interaction.overlap_cap``, the centre-line
distance below which the code freezes h; docs/flexible.md, "Overlap cap"): the law, the scene key, and the same
capped force on the NumPy backend and the compiled CPU engine for a pair pressed into overlap."""
from __future__ import annotations

import math

import numpy as np
import pytest

from test_flexible_dynamics import backend, frame_along

from fiberpipe.backends import cpu_build
from fiberpipe.physics import flexible as fx
from fiberpipe.scene import ConfigError, load_scene


def test_the_capped_law_is_eq_4_4_above_the_cap_and_constant_below():
    h = np.array([-0.5, -0.15, -0.1, 0.0, 0.05, 0.3])
    law = (150.0, 20.0, 50.0, 35.0)
    plain, capped = fx.normal_force_magnitude(h, *law), fx.normal_force_magnitude(h, *law, h_min=-0.15)
    assert np.array_equal(capped[1:], plain[1:]) and capped[0] == plain[1] == pytest.approx(150.0 * math.exp(3.0) - 50.0)
    assert plain[0] == pytest.approx(150.0 * math.exp(10.0) - 50.0)


def test_the_scene_key_is_a_centre_line_distance_in_0_2():
    base = {"model": "flexible", "n_fibers": 2, "segments": 5, "aspect_ratio": 25.0, "box": [200.0] * 3, "allow_small_box": True}
    assert load_scene(base).overlap_h_min == -math.inf
    assert load_scene({**base, "interaction": {"overlap_cap": 1.85}}).overlap_h_min == pytest.approx(-0.15)
    for bad in (0.0, 2.5, "near"):
        with pytest.raises(ConfigError, match="interaction.overlap_cap"):
            load_scene({**base, "interaction": {"overlap_cap": bad}})


def cpu_engine():
    """The compiled CPU engine's backend class (the test skipped where it does not build)."""
    try:
        from fiberpipe.backends.cpu_flexible import CpuFlexibleBackend, load_flexible_engine

        load_flexible_engine()
    except cpu_build.EngineUnavailable as exc:
        pytest.skip(f"the CPU engine does not build here: {exc}")
    return CpuFlexibleBackend


@pytest.mark.parametrize("cap", [None, 1.85])
def test_a_pair_pressed_into_overlap_feels_the_capped_force_on_both_engines(cap):
    """Two crossed straight fibers whose middle segments overlap by 0.3 b (h = -0.3): |F| = f(max(h, cap - 2))."""
    CpuFlexibleBackend = cpu_engine()
    coms = np.array([np.zeros(3), [0.0, 0.0, 1.7]])
    first = np.stack([frame_along([0, 1, 0]), frame_along([1, 0, 0])])
    cfg = {"bend_angle": 0.0, "dt": 1e-6, "interaction": {"f_rep": 150.0, "a_rep": 20.0, "a_att": 35.0, "overlap_cap": cap}}
    sc, ref = backend(cfg, coms, first)
    h = -0.3 if cap is None else cap - 2.0
    force = np.linalg.norm(ref._eval[0].normal_force, axis=1)
    assert force[2] == pytest.approx(150.0 * math.exp(-20.0 * h), rel=1e-12) and ref._eval[0].min_gap == pytest.approx(-0.3)
    eng = CpuFlexibleBackend(sc, ref.state)
    assert np.allclose(eng._eval[0].normal_force, ref._eval[0].normal_force, rtol=1e-12, atol=0.0)
    ref.advance(2), eng.advance(2)
    assert np.allclose(eng.state.position, ref.state.position, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("z, cap, overlaps, capped", [(1.7, None, 1, 0), (1.7, 1.85, 1, 1), (1.7, 1.5, 1, 0), (2.02, 1.85, 0, 0)])
def test_overlapping_pairs_and_those_below_the_cap_are_counted_in_the_records(z, cap, overlaps, capped):
    """The thesis code's ``overs`` (pairs with h < 0) and the pairs deeper than the cap (h < cap - 2), in the
    evaluation and the series record, alike on NumPy and the CPU engine: the crossed middle segments z apart, at
    h = -0.3 b, overlap; they are below a cap at 1.85 b (h_min = -0.15) but not one at 1.5 b (h_min = -0.5); at
    h = +0.02 b they are a contact (h < h_nor = 0.66 b) but no overlap."""
    CpuFlexibleBackend = cpu_engine()
    coms = np.array([np.zeros(3), [0.0, 0.0, z]])
    first = np.stack([frame_along([0, 1, 0]), frame_along([1, 0, 0])])
    cfg = {"bend_angle": 0.0, "dt": 1e-6, "interaction": {"f_rep": 150.0, "a_rep": 20.0, "a_att": 35.0, "overlap_cap": cap}}
    sc, ref = backend(cfg, coms, first)
    eng = CpuFlexibleBackend(sc, ref.state)
    for b in (ref, eng):
        ev, rec = b._eval[0], b.observe()[0]
        assert ev.min_gap == pytest.approx(z - 2.0) and ev.contacts == 1 and (ev.overlaps, ev.capped) == (overlaps, capped)
        assert (rec.overlaps, rec.capped_overlaps) == (overlaps, capped) and rec.as_kwargs()["overlaps"] == overlaps
