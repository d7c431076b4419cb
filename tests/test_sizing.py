"""The sizing and time-step rules the workflow's planner calls (fiberpipe.sizing, fiberpipe.stability): exact
values, the inverse relations and the bounds each rule promises."""
from __future__ import annotations

import math

import pytest

from fiberpipe.physics.geometry import image_reach
from fiberpipe.scene import ROTATIONAL_TIME_SCALE_BELOW_PECLET, fiber_volume
from fiberpipe.sizing import (BOX_REACH_MARGIN, FILL_MARGIN, fibers_to_fill, minimum_box_side,
                              volume_fraction_of_number_density)
from fiberpipe.step_laws import (courant_dt, dt_within_stability_law, isolated_rotational_diffusivity,
                                 round_down_two_digits, stability_law)


def test_image_reach_and_the_smallest_box():
    assert image_reach(10.0, 0.66, 2.0) == pytest.approx(14.66, abs=1e-12)
    # a short fiber: the reach binds; a long one with box_min_L = 3: three lengths bind
    assert minimum_box_side(1.0, 3.0, 0.66, 2.0) == pytest.approx(2 * (2 + 2 + 0.66 + 2) * BOX_REACH_MARGIN)
    assert minimum_box_side(10.0, 3.0, 0.66, 2.0) == 60.0
    for rp in (1.0, 3.0, 10.0, 50.0):
        assert minimum_box_side(rp, 0.0, 1.0, 1.5) > 2 * image_reach(2 * rp, 1.0, 1.5)


@pytest.mark.parametrize("rp, phi, side", [(3.0, 0.05, 20.0), (5.0, 0.45, 31.7), (10.0, 0.001, 80.0)])
def test_fibers_to_fill_reach_phi_and_no_more(rp, phi, side):
    n = fibers_to_fill(phi, side, rp)
    v = fiber_volume(rp) / side**3
    assert n * v >= phi and (n - 1) * v < phi * FILL_MARGIN
    assert fibers_to_fill(phi, side, rp, n_min=n + 5) == n + 5


def test_number_density_is_eq_2_122():
    rp = 5.0
    # nL^3 = 1 is one fiber per L^3: phi = v_fib / L^3
    assert volume_fraction_of_number_density(rp, 1.0) == pytest.approx(fiber_volume(rp) / (2 * rp) ** 3, rel=1e-15)
    assert volume_fraction_of_number_density(rp, 0.27) == pytest.approx(0.27 * volume_fraction_of_number_density(rp, 1.0))


def test_courant_rule_and_its_time_unit():
    low = ROTATIONAL_TIME_SCALE_BELOW_PECLET
    assert isolated_rotational_diffusivity(0.0) == 1.0 and isolated_rotational_diffusivity(0.5 * low) == 1.0
    assert isolated_rotational_diffusivity(100.0) == pytest.approx(0.01)
    # 0.015 / (3^2 3^2 1) = 1.85e-4 -> 1.8e-4 (two digits, down); at Pe = 100 the cap 5e-4 binds
    assert courant_dt(3.0, 0.0, 3.0, 0.015, 5e-4) == 1.8e-4
    assert courant_dt(3.0, 100.0, 3.0, 0.015, 5e-4) == 5e-4
    for x in (3.94e-5, 1.0, 9.99e-3, 0.123456):
        r = round_down_two_digits(x)
        assert r <= x and x - r < 10 ** (math.floor(math.log10(x)) - 1) * (1 + 1e-9)


def test_a_fixed_dt_is_kept_inside_the_stability_law_and_halved_beyond_it():
    limits = stability_law(14.0, 1.0, 20.0, 150.0)
    bound = min(limits.values())
    assert dt_within_stability_law(0.5 * bound, 14.0, 1.0, 20.0, 150.0) == (0.5 * bound, "")
    dt, why = dt_within_stability_law(2.0 * bound, 14.0, 1.0, 20.0, 150.0)
    assert dt <= 0.5 * bound and dt > 0.05 * bound and "limit" in why
    assert dt_within_stability_law(1.0, 14.0, 1.0, 20.0, 0.0) == (1.0, "")  # no repulsion: no contact law
